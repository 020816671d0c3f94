r"""A trained policy's linearised law around the cutting equilibrium, as a linear controller.

A policy with an observation history (``history = H`` control steps, newest first) acts as
``a[k] = pi(o[k])`` with ``o[k]`` the normalised stack of the measured channels ``y_m[k - j]`` (``j = 0 .. H-1``)
and, on the realistic rig (v1), of the actions already sent ``a[k - 1 - j]``. Around an operating point ``o*``
(the steady closed loop at a cutting condition, without sensor noise) its first-order law is::

    u[k] = sum_m sum_j b_mj y_m[k - j]  +  sum_j f_j u[k - 1 - j]          [V]

    b_mj = u_a  d pi / d o_mj  /  s_m,      f_j = d pi / d o_(action, j)

``u_a`` [V] the voltage of action 1 (the env's ``action_volts``, else ``u_max``), ``s_m`` the observation scale of
channel ``m`` (the rig's: ``ACC_SCALE`` m/s^2, ``u_max / R`` A, ``STROKE_SCALE`` m), the derivatives through the
observation normaliser (``VecNormalize``: ``1 / sqrt(var + eps)`` per entry) and the network (exact, by automatic
differentiation of the deterministic action). Per input ``m`` that is the sampled transfer function::

    C_m(z) = B_m(z) / (1 - F(z)),    B_m(z) = sum_j b_mj z^-j,    F(z) = sum_j f_j z^-(j+1)

:class:`LinearisedPolicy` is a :class:`lathe_env.analysis.frequency.LinearController`
(``frequency_response`` with the zero-order hold, ``discrete_state_space``), so the analysis closes the rig's
loop with it as with the PID and the LQG (``closed_loop_frf``, ``lobes``). The linearisation holds for small
signals: it says nothing of the policy's saturation or of the valve's dead band, which the simulator has.

A residual policy (:mod:`agents.residual`) sends ``u_s = u_base + r`` with ``r`` the network's term. Its law is
the base controller's, ``xb+ = Ab xb + Bb y + g u_s``, ``u_base = Cb xb + Db y`` (the LQG's filter is fed the
voltage sent, ``g = G``; the PID's memory does not read it, ``g = 0``), plus the network's tangent, whose action
history is the sum sent::

    u_s[k] = u_base[k] + sum_m sum_j b_mj y_m[k - j] + sum_j f_j u_s[k - 1 - j]

    b_mj = r_V d pi / d o_mj / s_m,      f_j = (r_V / u_max) d pi / d o_(action, j)

with ``r_V`` the residual's voltage of action 1. In ``z`` that is ``U_s = (P_m + B_m) / (1 - Q - F) Y_m`` with
``P_m``, ``Q`` the base's transfer functions from sensor ``m`` and from ``u_s`` to ``u_base``;
:class:`LinearisedResidual` holds it as one sampled state space. With the network's terms zero it is the base's
own law (tested).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.baselines.lqg import LQG
from lathe_env import default_params
from lathe_env.envs.config import EnvConfig
from lathe_env.envs.vector_env import TurningVectorEnv
from lathe_env.evaluation.rollout import policy_env_config
from lathe_env.evaluation.scoring import without_sensor_noise
from lathe_env.params import TurningParams
from lathe_env.plant.rigs import rig_for
from lathe_env.statespace import StateSpace, zero_order_hold

__all__ = ["LinearisedPolicy", "LinearisedResidual", "base_law", "linearise", "operating_point", "steady_state"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True, eq=False)
class LinearisedPolicy:
    """``u[k] = sum_m sum_j b[m, j] y_m[k-j] + sum_j f[j] u[k-1-j]`` (see the module docstring).

    ``inputs``: the plant outputs read (``("a_w", "i")`` on v0, ``("a_meas", "i", "stroke")`` on v1);
    ``b`` (n_inputs, H) [V per unit of input: V/(m/s^2), V/A, V/m]; ``f`` (H,) [1] (zeros on v0, whose
    observation has no actions); ``Ts`` [s] the control period; ``operating_point``: the raw observation the
    law is the tangent at.
    """

    name: str
    inputs: tuple[str, ...]
    b: FloatArray
    f: FloatArray
    Ts: float
    operating_point: FloatArray

    @property
    def history(self) -> int:
        """``H``: how many control steps of each input the law reads."""
        return int(self.b.shape[1])

    def discrete_state_space(self) -> StateSpace:
        """The law as ``xc+ = A xc + B y``, ``u = C xc + D y``: the state holds ``y_m[k-1 .. k-H+1]`` of every
        input and ``u[k-1 .. k-H]`` (shift registers)."""
        n_in, H = self.b.shape
        ny = n_in * (H - 1)
        n = ny + H
        C = np.zeros(n)
        for m in range(n_in):
            C[m * (H - 1) : (m + 1) * (H - 1)] = self.b[m, 1:]
        C[ny:] = self.f
        D = self.b[:, 0].copy()
        A = np.zeros((n, n))
        B = np.zeros((n, n_in))
        for m in range(n_in):
            o = m * (H - 1)
            if H > 1:
                B[o, m] = 1.0  # y_m[k] becomes y_m[(k+1)-1]
                for j in range(1, H - 1):
                    A[o + j, o + j - 1] = 1.0
        A[ny] = C  # u[k] = C xc + D y becomes u[(k+1)-1]
        B[ny] = D
        for j in range(1, H):
            A[ny + j, ny + j - 1] = 1.0
        return StateSpace(A, B, C[None, :], D[None, :], dt=self.Ts, inputs=self.inputs, outputs=("u",))

    def frequency_response(self, omega: NDArray[np.float64]) -> tuple[ComplexArray, ...]:
        """``C_m(e^{j omega Ts})`` times the zero-order hold ``(1 - e^{-j omega Ts}) / (j omega Ts)``, one array per
        input [V per unit of input], from the polynomials directly (checked against the state space in the tests)."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        H = self.history
        zinv = np.exp(-1j * w[:, None] * self.Ts * np.arange(H)[None, :])  # z^-j, j = 0 .. H-1
        den = 1.0 - (zinv * np.exp(-1j * w[:, None] * self.Ts)) @ self.f
        zoh = zero_order_hold(w, self.Ts)
        return tuple((zinv @ self.b[m]) / den * zoh for m in range(self.b.shape[0]))


@dataclass(frozen=True, eq=False)
class LinearisedResidual:
    """A residual policy's small-signal law: its ``base`` controller's (a sampled :class:`StateSpace` with inputs
    the sensors and ``"u_sent"``, output ``u_base`` [V]) plus the network's tangent ``residual`` (``b`` [V per unit
    of input], ``f`` [V per V of the voltage sent]), closed through the voltage sent (module docstring);
    ``base_name`` says which (``"lqg"``, ``"pid"``). A :class:`lathe_env.analysis.frequency.LinearController`."""

    name: str
    base: StateSpace
    residual: LinearisedPolicy
    base_name: str = "base"

    def __post_init__(self) -> None:
        if self.base.inputs != (*self.residual.inputs, "u_sent"):
            raise ValueError(
                f"{self.name}: the base reads {self.base.inputs}, the residual {self.residual.inputs} (+ u_sent)"
            )
        if np.any(self.base.D[:, -1] != 0.0):
            raise ValueError(f"{self.name}: the base's output must not depend on the voltage sent at the same step")
        if not math.isclose(self.base.dt, self.residual.Ts, rel_tol=1e-12):
            raise ValueError(f"{self.name}: the base samples every {self.base.dt} s, the residual {self.residual.Ts} s")

    @property
    def inputs(self) -> tuple[str, ...]:
        """The plant outputs read."""
        return self.residual.inputs

    @property
    def history(self) -> int:
        """``H``: the network's observation history [control steps]."""
        return self.residual.history

    @property
    def Ts(self) -> float:
        """The control period [s]."""
        return self.residual.Ts

    def discrete_state_space(self) -> StateSpace:
        """``x = (xb, y_m[k-1 .. k-H+1], u_s[k-1 .. k-H])``: the base's state and the network's shift registers,
        whose action register holds the voltage sent ``u_s = Cc x + Dc y``; the base is fed ``u_s``."""
        tan = self.residual.discrete_state_space()
        nb, nt = self.base.n_states, tan.n_states
        n_in = len(self.inputs)
        g = self.base.B[:, -1]
        Cc = np.concatenate([self.base.C[0], tan.C[0]])
        Dc = self.base.D[0, :n_in] + tan.D[0]
        A = np.zeros((nb + nt, nb + nt))
        A[:nb, :nb], A[nb:, nb:] = self.base.A, tan.A
        B = np.vstack([self.base.B[:, :n_in], tan.B])
        A[:nb] += np.outer(g, Cc)
        B[:nb] += np.outer(g, Dc)
        u_reg = nb + n_in * (self.history - 1)  # the register's newest entry: u_s[k] becomes u_s[(k+1)-1]
        A[u_reg], B[u_reg] = Cc, Dc
        return StateSpace(A, B, Cc[None, :], Dc[None, :], dt=self.Ts, inputs=self.inputs, outputs=("u",))

    def frequency_response(self, omega: NDArray[np.float64]) -> tuple[ComplexArray, ...]:
        """``C_m(e^{j omega Ts})`` times the zero-order hold, one array per input:
        ``C_m = (P_m + B_m) / (1 - Q - F)`` (module docstring), the base's ``P_m``, ``Q`` from its own state space
        and the network's polynomials directly. The combined state space has the network's shift registers, whose
        matrix has no eigenbasis, and direct solves at every frequency make an analytic limit take minutes; it is
        checked against this in the tests."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        z = np.exp(1j * w * self.Ts)
        T = self.base.transfer(z)[:, 0, :]  # (w, n_in + 1): P_m, then Q
        H = self.history
        zinv = z[:, None] ** -np.arange(H)[None, :]  # z^-j, j = 0 .. H-1
        den = 1.0 - T[:, -1] - (zinv / z[:, None]) @ self.residual.f
        zoh = zero_order_hold(w, self.Ts)
        return tuple((T[:, m] + zinv @ self.residual.b[m]) / den * zoh for m in range(len(self.inputs)))


def base_law(residual: Any, params: TurningParams) -> StateSpace:
    """The base of an :class:`agents.residual.ResidualController` as a sampled law with the voltage sent as its
    last input: the LQG's design at ``params``' speed and width of cut (``xb`` the filter's prior, ``Ab = F A1``,
    ``Bb = F M``, ``g = G``, ``Cb = -K A1``, ``Db = -K M``, :meth:`agents.lqg.LQGDesign.fused`); the PID's own
    law with ``g = 0``."""
    ctrl = residual.controller
    if isinstance(ctrl, LQG):
        d = ctrl.design_for(params.cut.rpm, params.cut.b0)
        FA1, FM, KA1, KM = d.fused()
        return StateSpace(
            FA1, np.column_stack([FM, d.G]), -KA1[None, :], np.append(-KM, 0.0)[None, :], d.Ts,
            inputs=(*d.sensors, "u_sent"), outputs=("u",),
        )  # fmt: skip
    ss = ctrl.discrete_state_space()
    return StateSpace(
        ss.A, np.column_stack([ss.B, np.zeros(ss.n_states)]), ss.C, np.column_stack([ss.D, np.zeros(1)]), ss.dt,
        inputs=(*ss.inputs, "u_sent"), outputs=ss.outputs,
    )  # fmt: skip


def operating_point(
    policy: Any,
    params: TurningParams,
    env_config: EnvConfig | Mapping[str, Any] | None = None,
    seconds: float = 2.0,
    seed: int = 0,
) -> FloatArray:
    """The raw observation of the steady closed loop at ``params`` without sensor noise: ``seconds`` [s] from a
    steady start (1 um off the cutting equilibrium), the last observation. A run that chatters or ends early
    has no equilibrium to linearise about: ``ValueError``. ``env_config`` defaults to the policy's own env
    options (its ``env_kwargs``); a caller's other value of one of them is a ``ValueError``
    (:func:`lathe_env.evaluation.rollout.policy_env_config`)."""
    cfg = policy_env_config(policy, env_config, "operating_point", params.version)
    return steady_state(policy, params, cfg, seconds, seed)[0]


def steady_state(
    policy: Any,
    params: TurningParams,
    env_config: EnvConfig | Mapping[str, Any] | None = None,
    seconds: float = 2.0,
    seed: int = 0,
) -> tuple[FloatArray, Any]:
    """:func:`operating_point` and the policy's memory there (what its ``predict`` returned last: a residual's
    base filter and model state), to continue the run from it. ``env_config`` defaults to the policy's own env
    options (its ``env_kwargs``); a caller's other value of one of them is a ``ValueError``
    (:func:`lathe_env.evaluation.rollout.policy_env_config`)."""
    quiet = without_sensor_noise(params)
    quiet = quiet.replace(sim=quiet.sim.replace(episode_s=max(seconds, quiet.sim.dt_control * 2)))
    cfg = policy_env_config(policy, env_config, "steady_state", params.version)
    cfg = cfg.replace(randomize=None, version=params.version)
    venv = TurningVectorEnv(1, [quiet], config=cfg)
    who = getattr(policy, "name", "policy")
    try:
        obs, _ = venv.reset(seed=[seed], options={"start": "steady"})
        n = round(seconds / quiet.sim.dt_control) - 1
        state = None
        start = np.ones(1, dtype=bool)
        peak = 0.0
        for _ in range(n):
            act, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
            start[:] = False
            obs, _, term, trunc, info = venv.step(np.asarray(act, dtype=np.float64).reshape(1, -1))
            if term[0] or trunc[0]:
                raise ValueError(f"{who}: the run ended before {seconds} s: no equilibrium to linearise about")
            peak = abs(float(info["vibration"][0])) if "vibration" in info else peak
    finally:
        venv.close()
    if peak > 1e-6:
        raise ValueError(f"{who}: still vibrating ({peak * 1e6:.3g} um) after {seconds} s: no equilibrium")
    return np.asarray(obs[0], dtype=np.float64), state


def linearise(
    policy: Any, params: TurningParams | None = None, operating: FloatArray | None = None
) -> LinearisedPolicy | LinearisedResidual:
    """The tangent law of an :class:`agents.policy_files.SB3Policy` (a feed-forward SB3 model with an observation
    history and the measured observation) at ``operating`` (a raw observation; default
    :func:`operating_point` at ``params``, default the nominal machine of the model's rig).

    A residual policy's law is its base's plus the network's tangent (:class:`LinearisedResidual`), the base
    scheduled on ``params``' speed and width of cut; ``params`` must then be the base's nominal machine at that
    condition. Recurrent policies and the full-state observation are refused with a one-line ``ValueError``
    (their law is not a function of the observation alone, or not of a measured one)."""
    import torch  # the SB3 extra: imported when used

    cfg = policy.env_config
    name = getattr(policy, "name", "policy")
    if cfg.obs != "measured":
        raise ValueError(f"{name}: only the measured observation is linearised, the model reads {cfg.obs!r}")
    if "Recurrent" in type(policy.model).__name__:
        raise ValueError(f"{name}: a recurrent policy's law has the LSTM's state; not a function of the observation")
    p = default_params(cfg.version) if params is None else params
    residual = getattr(policy, "residual", None)
    if residual is not None:
        nominal = residual.controller.params
        if p.replace(cut=nominal.cut) != nominal:
            raise ValueError(f"{name}: a residual policy is linearised on its base's nominal machine only")
        policy.schedule([p.cut.rpm], [p.cut.b0])  # the base as the benchmark runs it at this condition
    o_star = operating_point(policy, p, cfg) if operating is None else np.asarray(operating, dtype=np.float64)
    rig = rig_for(cfg.version)
    n_ch = len(rig.sensors)
    H = cfg.history
    if o_star.shape != (cfg.n_obs,):
        raise ValueError(f"{name}: operating point of shape {o_star.shape}, the observation has {cfg.n_obs} entries")
    norm = policy.normalization
    mean = np.zeros_like(o_star) if norm is None else np.asarray(norm["mean"], dtype=np.float64)
    scale = np.ones_like(o_star) if norm is None else 1.0 / np.sqrt(np.asarray(norm["var"]) + norm["epsilon"])
    z = (o_star - mean) * scale
    clip = np.inf if norm is None else float(norm["clip_obs"])
    inside = np.abs(z) < clip  # a clipped entry has no influence on small signals
    net = policy.model.policy
    net.set_training_mode(False)

    def act(zt: Any) -> Any:
        # SB3's deterministic action as a tensor (predict() returns numpy): squashed for SAC and TD3, the mean for
        # PPO, whose predict() clips to the action space (inactive at an equilibrium inside it)
        return net._predict(zt[None, :], deterministic=True).reshape(-1)[0]

    zt = torch.tensor(np.clip(z, -clip, clip), dtype=torch.float32)
    grad = torch.autograd.functional.jacobian(act, zt).detach().cpu().numpy().astype(np.float64)
    dpi_do = grad * scale * inside  # d action / d raw observation entry
    # the voltage of the network's action 1 [V], and of the observation's action entry 1 (the action sent)
    u_a = cfg.action_volts if cfg.action_volts is not None else p.valve.u_max
    u_o = u_a
    if residual is not None:
        u_a, u_o = residual.residual_volts, p.valve.u_max
    # the programmed condition (observe_condition), after the history, is constant in a cut: no small signal
    per_step = dpi_do[: cfg.n_signals].reshape(H, n_ch)  # rows: lag j (newest first); columns: channels
    scales = rig.channel_scales(p)  # [SI per observed unit] of each channel
    signal = [j for j, c in enumerate(rig.sensors) if c.source != "action"]
    echo = [j for j, c in enumerate(rig.sensors) if c.source == "action"]
    b = np.stack([u_a * per_step[:, m] / scales[m] for m in signal])
    f = u_a / u_o * per_step[:, echo[0]] if echo else np.zeros(H)  # [V per V of the voltage sent]
    inputs = rig.sensor_names
    tangent = LinearisedPolicy(name=name, inputs=inputs, b=b, f=f, Ts=p.sim.dt_control, operating_point=o_star)
    return tangent if residual is None else LinearisedResidual(name, base_law(residual, p), tangent, residual.base)
