"""Typed, frozen, unit-carrying parameters of the turning model.

Every field is in SI units and carries its unit, its source and its admissible range in the dataclass field
metadata (``dataclasses.fields(MechParams)[0].metadata``). Validation happens at construction and raises
``ValueError`` naming the offending field, e.g. ``ValueError: mech.m_w must be > 0, got -1.0``.

The defaults describe a steel bar of 40 mm diameter and 1000 mm length turned between chuck and tailstock,
supported by the hydraulic active holder, with a Moog 760-class flow servovalve. "computed" means derived from the
physics, "estimate" a typical value a user with a real rig replaces (the parameter table of ``docs/physics.md``).

Examples
--------
>>> import lathe_env
>>> p = lathe_env.default_params()
>>> p2 = p.replace(cut=p.cut.replace(b0=1.5e-4, rpm=1800.0))
>>> p2.cut.tau
0.03333333333333333
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lathe_env.param_fields import Group, choice, param

__all__ = [
    "SUPPORTS",
    "VERSIONS",
    "BarParams",
    "CutParams",
    "HydraulicParams",
    "MechParams",
    "SensorParams",
    "SimParams",
    "TurningParams",
    "ValveParams",
    "default_params",
]

#: Largest delay buffer (in physics sub-steps) a parameter set may ask for: 2e7 samples are 160 MB per env.
MAX_DELAY_SUBSTEPS = 20_000_000
#: Longest episode [control steps]: an env draws its episode's sensor noise at reset (16 bytes a step), so 2e6
#: steps (1000 s at 2 kHz) are 32 MB per env.
MAX_EPISODE_STEPS = 2_000_000


@dataclass(frozen=True)
class MechParams(Group):
    """Masses, dampings and stiffnesses of the four-mass system (paper eq. 2, Fig. 2).

    Coordinates: cutting tool ``x_ct``, workpiece at the cutting point ``x_w``, holder body ``x_b``, eliminator
    mass ``x_e`` [m]. Dampings ``h_*`` in N s/m, stiffnesses ``k_*`` in N/m, masses ``m_*`` in kg.
    """

    _group = "mech"
    m_ct: float = param(0.8, "kg", "estimate: tool in turret, about 1.1 kHz")
    h_ct: float = param(339.0, "N s/m", "estimate: zeta = 3 % of the tool mode", ">=0")
    k_ct: float = param(4.0e7, "N/m", "estimate: tool in turret")
    m_w: float = param(4.73, "kg", "computed: modal mass at the cut, clamped-pinned bar 40 x 1000 mm, 126.9 Hz")
    h_w: float = param(150.0, "N s/m", "estimate: holder jaws to workpiece", ">=0")
    h_ws: float = param(113.0, "N s/m", "computed: zeta = 1.5 % of the bar mode (bars: 0.5-3 %)", ">=0")
    k_ws: float = param(3.0e6, "N/m", "computed: bar to spindle/ground, Euler-Bernoulli (static 2.90e6)")
    k_w: float = param(1.5e6, "N/m", "estimate: holder jaws to workpiece, effective at the cut", ">=0")
    m_b: float = param(12.0, "kg", "estimate: holder body, about 178 Hz")
    h_b: float = param(805.0, "N s/m", "estimate: zeta = 3 % of the holder mode", ">=0")
    k_b: float = param(1.5e7, "N/m", "estimate: holder body to machine bed")
    m_e: float = param(3.0, "kg", "estimate: eliminator mass")
    h_e: float = param(60.0, "N s/m", "estimate: cylinder friction, viscous", ">=0")
    #: the bar's second bending mode seen at the cut (``bar.n_modes = 2``; 0: absent), set by
    #: ``lathe_env.workpiece.bar_at``: effective mass, stiffness and damping of that mode at the tool's position
    m_w2: float = param(0.0, "kg", "computed: second bar mode at the cut (lathe_env.workpiece); 0 = absent", ">=0")
    k_ws2: float = param(0.0, "N/m", "computed: second bar mode at the cut; 0 = absent", ">=0")
    h_ws2: float = param(0.0, "N s/m", "computed: second bar mode at the cut; 0 = absent", ">=0")

    def _check(self) -> None:
        second = (self.m_w2, self.k_ws2)
        if any(v > 0 for v in second) and not all(v > 0 for v in second):
            raise ValueError(
                f"mech.m_w2 and mech.k_ws2 (the bar's second mode) must both be > 0 or both 0, got {second}"
            )


@dataclass(frozen=True)
class ValveParams(Group):
    """Servovalve coil, spool and amplifier (paper eqs. 3-4).

    ``L di/dt + R i = u``; ``x_v'' + 2 zeta omega_n x_v' + omega_n^2 x_v = omega_n^2 i / i_max`` with the spool
    position ``x_v`` normalised to [-1, 1] of full stroke.
    """

    _group = "valve"
    L: float = param(0.22, "H", "estimate: 760-class coil")
    R: float = param(200.0, "ohm", "estimate: 760-class coil, rated 15 mA / 200 ohm")
    i_max: float = param(0.015, "A", "estimate: rated current of a 760-class valve")
    omega_n: float = param(2 * math.pi * 150.0, "rad/s", "estimate: -90 deg phase at 100-200 Hz for this class")
    zeta: float = param(0.6, "1", "estimate: spool damping ratio")
    u_max: float = param(10.0, "V", "servo amplifier range")
    # The servovalve's nonidealities (Turning-v1), fractions of the rated current i_max, between the coil current
    # and the spool command (lathe_env.plant.turning): 0 is the paper's ideal valve (Turning-v0).
    threshold: float = param(0.0, "1", "dead band half-width, fraction of i_max (v1: V1_THRESHOLD)", "fraction")
    hysteresis: float = param(0.0, "1", "width of the play loop, fraction of i_max (v1: V1_HYSTERESIS)", "fraction")
    null_bias: float = param(
        0.0, "1", "null shift, fraction of i_max; zero flow at i = -null_bias i_max", "signed fraction"
    )


@dataclass(frozen=True)
class HydraulicParams(Group):
    """Flow gain, cylinder and oil (paper eqs. 5-13).

    ``P_L' = (4 beta / V0) (K_q x_v - A_p (x_e' - x_b'))`` and ``F_ext = A_p P_L``.
    """

    _group = "hydraulic"
    K_q: float = param(5.5e-4, "m^3/s", "rated 19 L/min at 70 bar drop scaled by sqrt(210/70), full spool")
    A_p: float = param(5.5e-4, "m^2", "computed: 32 mm bore, 18 mm rod")
    V0: float = param(2.0e-5, "m^3", "estimate: both chambers together, V_A = V_B = V0/2")
    beta: float = param(1.4e9, "Pa", "mineral oil, effective bulk modulus (1.2-2 GPa)")
    P_s: float = param(21.0e6, "Pa", "supply pressure, 210 bar")
    # Cylinder end stops (Turning-v1): 0 is no stop (the paper's model, Turning-v0).
    stroke_max: float = param(0.0, "m", "half stroke of the cylinder, |x_e - x_b| at the stops; 0: none (v0)", ">=0")
    k_stop: float = param(1.0e8, "N/m", "estimate: end cushion contact stiffness (contact mode about 920 Hz)")
    h_stop: float = param(1.73e4, "N s/m", "estimate: end cushion damping, zeta = 0.5 of the contact mode", ">=0")

    @property
    def k_h(self) -> float:
        """Hydraulic stiffness of the closed cylinder ``4 beta A_p^2 / V0`` [N/m]."""
        return 4.0 * self.beta * self.A_p**2 / self.V0


#: Spindle speed of the default cutting condition [1/min]; see :func:`default_params`.
DEFAULT_RPM = 1500.0
#: Width of cut of the default condition [m]: 1.3 x the analytic passive limit at DEFAULT_RPM (0.18818 mm).
DEFAULT_B0 = 2.447e-4


#: Force laws of :class:`CutParams`: ``"linear"`` (the paper's ``F = b0 k_s h``) or ``"kienzle"``.
FORCE_LAWS = ("linear", "kienzle")
#: The Kienzle law's reference chip thickness [m]: ``kc1.1`` is the specific force at h = 1 mm (b = 1 mm).
KIENZLE_H_REF = 1.0e-3


@dataclass(frozen=True)
class CutParams(Group):
    r"""The cutting process (paper eq. 14 and its realistic rig's extensions).

    Chip thickness ``h = a0 - d(t) + s(t - tau)``; force ``F_mp = b0 k(h) h (1 + eps(t))`` while ``h > 0``:

    * ``force_law = "linear"`` (the paper's, v0 and v1): ``k(h) = k_s``;
    * ``force_law = "kienzle"`` (v2): ``k(h) = kc11 (h / 1 mm)^-mc`` (Kienzle); the analysis (lobes, LQG) uses
      its tangent at the nominal chip, :attr:`k_t` ``= (1 - mc) kc11 (a0 / 1 mm)^-mc``, so the analytic lobes
      hold for small vibration; the static force :attr:`F0` is its secant ``b0 kc11 a0 (a0 / 1 mm)^-mc``;
    * ``eps(t)``: the force's random variation, a stationary Gauss-Markov (Ornstein-Uhlenbeck) process of standard
      deviation ``force_sigma`` and corner ``force_corner_hz`` (a first-order shaping filter driven by white
      noise; two-sided spectrum ``S_eps(w) = sigma^2 w_c / (pi (w^2 + w_c^2))``, ``w_c = 2 pi force_corner_hz``);
      0 on v0 and v1;
    * a slow variation of the material along the bar, ``kc11 (1 + eta(x))`` with ``eta`` a smooth random field
      of standard deviation ``hardness_sigma`` and correlation length ``hardness_length``, drawn per episode by
      the environment (:mod:`lathe_env.envs.scenario`); 0 on v0 and v1.

    ``r_eps`` is the tool's nose radius, which with the feed ``a0`` makes the feed marks of the surface
    (:mod:`lathe_env.evaluation.surface`).
    """

    _group = "cut"
    k_s: float = param(2.0e9, "N/m^2", "2000 N/mm^2: C45 steel, kc1 = 1500 N/mm^2, mc = 0.22 at h = 0.1-0.2 mm")
    b0: float = param(DEFAULT_B0, "m", "1.3 x passive b_lim at the default rpm (chatters without control)", ">=0")
    a0: float = param(1.0e-4, "m", "finishing feed 0.1 mm/rev (chip thickness)")
    rpm: float = param(DEFAULT_RPM, "1/min", "150-250 m/min at D = 40 mm, carbide on steel")
    force_law: str = choice("linear", FORCE_LAWS, "linear: the paper's eq. 14 (v0, v1); kienzle: v2")
    kc11: float = param(1.5e9, "N/m^2", "Kienzle kc1.1 = 1500 N/mm^2 at h = 1 mm, b = 1 mm: C45 (the k_s source)")
    mc: float = param(0.22, "1", "Kienzle exponent: C45 (the k_s source)", ">=0")
    r_eps: float = param(8.0e-4, "m", "tool nose radius: a finishing insert's 0.8 mm (ISO corner code 08)")
    force_sigma: float = param(
        0.0, "1", "std of the force's random variation, fraction of the mean (v2: V2_FORCE_SIGMA); 0: none", ">=0"
    )
    force_corner_hz: float = param(2000.0, "Hz", "corner of the force noise's shaping filter (v2: V2_FORCE_CORNER_HZ)")
    hardness_sigma: float = param(
        0.0, "1", "std of kc1.1 along the bar, fraction (v2: V2_HARDNESS_SIGMA); 0: uniform bar stock", ">=0"
    )
    hardness_length: float = param(0.3, "m", "correlation length of that variation along the bar (estimate)")

    def _check(self) -> None:
        if self.force_law == "kienzle" and self.k_s != CutParams.k_s:
            raise ValueError(
                f"cut.k_s = {self.k_s!r} is the linear law's coefficient; the Kienzle law (cut.force_law = "
                "'kienzle') reads cut.kc11 and cut.mc"
            )
        if not self.mc < 1:
            raise ValueError(f"cut.mc must be < 1 (the force grows with the chip), got {self.mc!r}")
        if not self.force_sigma < 0.5:
            raise ValueError(f"cut.force_sigma must be < 0.5 (a fraction of the mean force), got {self.force_sigma!r}")
        if not self.hardness_sigma < 0.5:
            raise ValueError(f"cut.hardness_sigma must be < 0.5 (a fraction of kc1.1), got {self.hardness_sigma!r}")

    @property
    def tau(self) -> float:
        """Spindle period ``60 / rpm`` [s], the regenerative delay."""
        return 60.0 / self.rpm

    def specific_force(self, h: float) -> float:
        """The specific cutting force ``k(h)`` [N/m^2] at chip thickness ``h`` [m] > 0 (``F = b0 k(h) h``)."""
        if self.force_law == "linear":
            return self.k_s
        return self.kc11 * (h / KIENZLE_H_REF) ** -self.mc

    @property
    def k_t(self) -> float:
        """The small-signal specific force [N/m^2]: ``dF/dh / b0`` at the nominal chip ``a0`` (``k_s`` for the
        linear law; ``(1 - mc) k(a0)`` for Kienzle's), the stiffness of the linearised cut."""
        if self.force_law == "linear":
            return self.k_s
        return (1.0 - self.mc) * self.specific_force(self.a0)

    @property
    def F0(self) -> float:
        """The static cutting force of steady cutting ``b0 k(a0) a0`` [N] (at the nominal chip)."""
        return self.b0 * self.specific_force(self.a0) * self.a0


@dataclass(frozen=True)
class SensorParams(Group):
    """Measurement noise (1 sigma, white at the control rate) added to observations, never to ``info``."""

    _group = "sensor"
    acc_noise: float = param(
        0.05,
        "m/s^2",
        "estimate: a non-contact probe of the workpiece at the cut, 0.06 um at 150 Hz (docs/physics.md)",
        ">=0",
    )
    current_noise: float = param(1e-5, "A", "estimate: coil current sense", ">=0")
    stroke_noise: float = param(1e-6, "m", "estimate: LVDT on the eliminator stroke, 0.01 % of a 10 mm range", ">=0")
    aa_cutoff_hz: float = param(
        0.0, "Hz", "anti-aliasing filter of the accelerometer, 2nd-order Butterworth corner; 0: none (v0)", ">=0"
    )


@dataclass(frozen=True)
class SimParams(Group):
    """Rates and episode length. The physics sub-step is ``1 / (control_hz * substeps)``."""

    _group = "sim"
    control_hz: float = param(2000.0, "Hz", "control rate of the paper's digital controller (estimate)")
    substeps: int = param(10, "1", "physics sub-steps per control step; halving changes d(t) < 1e-3", "int>=1")
    episode_s: float = param(
        1.0, "s", "episode length: 2000 control steps, about 1.75 e-foldings of the default passive chatter"
    )
    latency_steps: int = param(
        0,
        "1",
        "control periods between measurement and actuation (v1: 1, the DAC written at the next sample)",
        "int>=0",
    )

    @property
    def dt_control(self) -> float:
        """Control period [s]."""
        return 1.0 / self.control_hz

    @property
    def dt(self) -> float:
        """Physics sub-step [s]."""
        return 1.0 / (self.control_hz * self.substeps)

    @property
    def max_steps(self) -> int:
        """Control steps per episode (truncation)."""
        return max(1, round(self.episode_s * self.control_hz))

    def _check(self) -> None:
        if self.max_steps > MAX_EPISODE_STEPS:
            raise ValueError(
                f"sim.episode_s = {self.episode_s!r} s at sim.control_hz = {self.control_hz!r} Hz is "
                f"{self.max_steps} control steps, more than the {MAX_EPISODE_STEPS} an episode may have (its sensor "
                f"noise is drawn at reset: 16 bytes a step per env)"
            )


#: Support cases of the bar (:class:`BarParams`), named tailstock end first: the chuck clamps the bar at
#: x = L, the tailstock centre pins it at x = 0 (position in metres from the tailstock end).
SUPPORTS = ("clamped-pinned", "pinned-pinned", "clamped-free", "clamped-clamped")


@dataclass(frozen=True)
class BarParams(Group):
    """The workpiece as an Euler-Bernoulli round bar between its supports (``lathe_env.workpiece``).

    Positions along the bar are in metres from the tailstock end (``x = 0``; the chuck is at ``x = L``).
    ``supports``: ``"clamped-pinned"`` (chuck clamped at ``x = L``, tailstock centre pinned at ``x = 0``; the
    default), ``"pinned-pinned"``, ``"clamped-free"`` (chuck only: the free tip is at ``x = 0``) or
    ``"clamped-clamped"``. The tool can cut at ``margin <= x <= L - margin`` (:attr:`working_range`).
    ``lathe_env.workpiece.bar_at`` reduces the bar to ``mech.m_w``, ``k_ws``, ``h_ws`` at a position.
    """

    _group = "bar"
    L: float = param(1.0, "m", "estimate: bar length between chuck and tailstock centre")
    d: float = param(0.040, "m", "estimate: bar diameter")
    E: float = param(210e9, "Pa", "steel, Young's modulus")
    rho: float = param(7850.0, "kg/m^3", "steel, density")
    zeta: float = param(0.015, "1", "estimate: modal damping ratio of every bending mode (bars: 0.5-3 %)", ">=0")
    margin: float = param(0.05, "m", "estimate: tool clearance from the chuck jaws and the tailstock centre", ">=0")
    supports: str = choice("clamped-pinned", SUPPORTS, "chuck clamped at x = L, tailstock centre pinned at x = 0")
    n_modes: int = param(1, "1", "bending modes of the bar in the plant: 1 (one state pair) or 2", "int>=1")

    def _check(self) -> None:
        if self.n_modes not in (1, 2):
            raise ValueError(f"bar.n_modes must be 1 or 2, got {self.n_modes!r}")
        if not self.zeta < 1:
            raise ValueError(f"bar.zeta must be < 1 (an underdamped mode), got {self.zeta!r}")
        if not self.d < self.L:
            raise ValueError(f"bar.d = {self.d!r} m must be smaller than bar.L = {self.L!r} m (a slender bar)")
        if not 2.0 * self.margin < self.L:
            raise ValueError(f"bar.margin = {self.margin!r} m leaves no working length on bar.L = {self.L!r} m")

    @property
    def A(self) -> float:
        """Cross-section ``pi d^2 / 4`` [m^2]."""
        return math.pi * self.d**2 / 4.0

    @property
    def EI(self) -> float:
        """Bending stiffness ``E pi d^4 / 64`` [N m^2]."""
        return self.E * math.pi * self.d**4 / 64.0

    @property
    def mass(self) -> float:
        """Mass of the bar ``rho A L`` [kg] (the generalised mass of every mode, ``lathe_env.workpiece``)."""
        return self.rho * self.A * self.L

    @property
    def working_range(self) -> tuple[float, float]:
        """The positions where the tool can cut, ``(margin, L - margin)`` [m from the tailstock end]."""
        return (self.margin, self.L - self.margin)

    def check_position(self, position: float, name: str = "position") -> float:
        """``position`` [m from the tailstock end] as a float if it lies on the bar (``0 <= position <= L``),
        else ``ValueError`` naming ``name`` (NaN, infinities and non-numbers included)."""
        if isinstance(position, bool | np.bool_) or not isinstance(position, numbers.Real):
            raise ValueError(f"{name} must be a real number of metres from the tailstock end, got {position!r}")
        x = float(position)
        if not 0.0 <= x <= self.L:  # False for NaN
            raise ValueError(f"{name} must be in [0, bar.L = {self.L!r}] m from the tailstock end, got {position!r}")
        return x


#: Rig versions: 0 the paper's idealised rig, 1 the realistic rig, 2 the realistic rig with the real cutting process.
VERSIONS = (0, 1, 2)

#: The fields only the realistic rig models, with the value that means "absent" (the paper's ideal rig, v0).
_V1_ONLY = {
    ("valve", "threshold"): 0.0,
    ("valve", "hysteresis"): 0.0,
    ("valve", "null_bias"): 0.0,
    ("hydraulic", "stroke_max"): 0.0,
    ("sensor", "aa_cutoff_hz"): 0.0,
}
#: The fields only the cutting process of version 2 models, with the value that means "absent" (v0 and v1).
_V2_ONLY = {
    ("cut", "force_law"): "linear",
    ("cut", "force_sigma"): 0.0,
    ("cut", "hardness_sigma"): 0.0,
}


@dataclass(frozen=True)
class TurningParams:
    """All parameters of the model, in groups ``mech``, ``valve``, ``hydraulic``, ``cut``, ``sensor``, ``sim``,
    ``bar`` (the workpiece as a beam, which :func:`lathe_env.workpiece.bar_at` reduces to ``mech.m_w``, ``k_ws``,
    ``h_ws`` at the tool's position; the model itself reads ``mech`` only) and the rig ``version`` (0: the paper's
    idealised rig, ``Turning-v0``; 1: the realistic rig, ``Turning-v1``, see :func:`default_params`).

    Frozen; change with :meth:`replace` (or :func:`dataclasses.replace`), which validates again. Version 0 has
    no servovalve nonidealities, end stops or anti-aliasing filter: setting one of them on it raises
    ``ValueError`` (use ``default_params(version=1)``), so that nothing is silently ignored.
    """

    mech: MechParams = field(default_factory=MechParams)
    valve: ValveParams = field(default_factory=ValveParams)
    hydraulic: HydraulicParams = field(default_factory=HydraulicParams)
    cut: CutParams = field(default_factory=CutParams)
    sensor: SensorParams = field(default_factory=SensorParams)
    sim: SimParams = field(default_factory=SimParams)
    bar: BarParams = field(default_factory=BarParams)
    version: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.version, bool) or self.version not in VERSIONS:
            raise ValueError(f"version must be one of {VERSIONS}, got {self.version!r}")
        object.__setattr__(self, "version", int(self.version))
        types = {
            "mech": MechParams,
            "valve": ValveParams,
            "hydraulic": HydraulicParams,
            "cut": CutParams,
            "sensor": SensorParams,
            "sim": SimParams,
            "bar": BarParams,
        }
        for name, cls in types.items():
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name} must be a {cls.__name__}, got {type(getattr(self, name)).__name__}")
        # The delayed surface s(t - tau) is interpolated between stored sub-steps strictly in the past, so the
        # delay must span at least two sub-steps; and the ring buffer must stay a sensible size.
        delay_steps = self.cut.tau / self.sim.dt
        if delay_steps < 2.0:
            raise ValueError(
                f"sim.substeps/sim.control_hz: the sub-step {self.sim.dt:.3g} s is too coarse for the delay "
                f"tau = 60/cut.rpm = {self.cut.tau:.3g} s (needs tau >= 2 sub-steps)"
            )
        if delay_steps > MAX_DELAY_SUBSTEPS:
            raise ValueError(
                f"cut.rpm = {self.cut.rpm!r} with sim.control_hz = {self.sim.control_hz!r} and sim.substeps = "
                f"{self.sim.substeps!r} gives a delay of {delay_steps:.3g} sub-steps, more than the "
                f"{MAX_DELAY_SUBSTEPS} the delay buffer allows"
            )
        if self.bar.n_modes == 1 and self.mech.m_w2 > 0:
            raise ValueError(
                f"mech.m_w2 = {self.mech.m_w2!r} kg is a second bar mode, but bar.n_modes = 1 (set bar.n_modes = 2)"
            )
        if self.version < 2:
            for (group, name), absent in _V2_ONLY.items():
                if getattr(getattr(self, group), name) != absent:
                    raise ValueError(
                        f"{group}.{name} is modelled by the rig with the real cutting process only (version 2); "
                        f"version {self.version} has {absent!r}: use lathe_env.default_params(version=2)"
                    )
        if self.version == 0:
            for (group, name), absent in _V1_ONLY.items():
                if getattr(getattr(self, group), name) != absent:
                    raise ValueError(
                        f"{group}.{name} is modelled by the realistic rig only (version 1); the paper's ideal rig "
                        f"(version 0) has {absent!r}: use lathe_env.default_params(version=1)"
                    )
        else:
            if self.hydraulic.stroke_max <= 0:
                raise ValueError(
                    f"hydraulic.stroke_max must be > 0 on version {self.version}, got {self.hydraulic.stroke_max!r}"
                )
            if not self.sensor.aa_cutoff_hz > 0:
                raise ValueError(
                    f"sensor.aa_cutoff_hz must be > 0 on version {self.version}, got {self.sensor.aa_cutoff_hz!r}"
                )
            geometric = self.hydraulic.V0 / (2.0 * self.hydraulic.A_p)
            if self.hydraulic.stroke_max >= geometric:
                raise ValueError(
                    f"hydraulic.stroke_max = {self.hydraulic.stroke_max!r} m must be below the oil column's length "
                    f"V0 / (2 A_p) = {geometric:.4g} m (each chamber keeps some oil at its stop)"
                )

    def replace(self, **changes: Any) -> TurningParams:
        """A copy with whole groups replaced, e.g. ``p.replace(cut=p.cut.replace(b0=1e-4))``."""
        return dataclasses.replace(self, **changes)


# ---------------------------------------------------------------------------------------- the realistic rig (v1)
# Sources: each ``V1_*`` constant below names its own (the parameter table of docs/physics.md lists them). The
# passive machine is v0's (valve closed, same oil column), so the passive lobes are the same; what changes is the
# valve's size, its nonidealities, the stops, the sensor chain and the controller's timing.

#: Flow gain at full spool [m^3/s]: 0.108 L/min no-load at 210 bar, a low-flow servovalve rated 0.062 L/min at
#: 70 bar valve drop (scaled by sqrt(210/70)): the micro servovalve class (Moog 30 series: up to 12 L/min at
#: 210 bar, smaller ratings available) at its small end or below it (an estimate: a user confirms it against a
#: maker's low-flow range, or restricts a micro valve's ports). v0's 19 L/min valve (1 m/s of no-load piston
#: speed) put every controller at 0.1 % of rated current, below any valve's threshold; valve makers warn that
#: oversizing the flow capacity needlessly reduces accuracy. Sizing rule used here: the re-tuned PID commands
#: 5-50 % of rated current (RMS over the default episode from tool entry), so that the 0.2 % threshold and the
#: 2 % hysteresis are small against its signal, while the entry transient still stays below rated current
#: (a valve 50 x below v0's, 0.66 L/min, left the PID at 1.9 % and a 0.7 um hysteresis limit cycle; 8 x smaller
#: still, the entry transient saturated the coil). The passive machine does not depend on it (valve closed).
V1_K_Q = 1.8e-6
#: Amplifier range [V] = R i_max: the action range maps to the rated current at DC (v0's 10 V gave 50 mA of
#: steady current, 3.3 x rated, so 70 % of its range only drove the spool into its stop).
V1_U_MAX = 3.0
#: Dead band half-width, fraction of rated current: Vickers SA4 data (deadband 0.2 %); Moog 760 class < 0.5 %.
V1_THRESHOLD = 0.002
#: Width of the hysteresis loop, fraction of rated current: Vickers SA4 data (< 2 %); Moog 760 class < 3 %.
V1_HYSTERESIS = 0.02
#: Half stroke [m]: a 32 mm bore compact cylinder of 20 mm stroke (estimate; the oil column V0 / (2 A_p) is
#: 18.2 mm per chamber at mid-stroke, so each chamber keeps 8 mm of oil at its stop).
V1_STROKE_MAX = 0.010
#: Anti-aliasing corner [Hz]: a 2nd-order Butterworth at a quarter of the 2 kHz sampling rate (estimate; the
#: usual choice of a fixed analogue filter before the ADC, -12 dB at the Nyquist frequency).
V1_AA_CUTOFF_HZ = 500.0
#: Control periods between a measurement and its actuation: the controller writes its DAC at the next sample.
V1_LATENCY_STEPS = 1
#: Bending modes of the bar in the realistic rig's plant: the first alone is 15-30 % too stiff at the cut over
#: much of the bar (``lathe_env.workpiece``) and moves the local stability limit by up to 15 %; two modes bring
#: the static error under 4 % over 0.2-0.7 m. Without a position (``mech.m_w2 = 0``) the second mode is absent.
V1_BAR_MODES = 2


# ------------------------------------------------------------------------- the real cutting process (v2)
#: Standard deviation of the cutting force's random variation, fraction of its mean: measured force signals in
#: turning are Gaussian with a standard deviation of 4-9 % of the mean (Fodor, Sykora, Bachrathy, Int J Adv Manuf
#: Technol 2020, doi 10.1007/s00170-020-05877-8), from chip formation, material inhomogeneity and friction.
V2_FORCE_SIGMA = 0.05
#: Corner of the force noise's first-order shaping filter [Hz] (estimate): flat through every mode of the machine
#: (the tool's 1.1 kHz is the highest) and a decade below the physics' 20 kHz sub-step rate, where the sampled
#: process keeps the continuous one's spectrum to 1 % in the structure's band (lathe_env.plant.process).
V2_FORCE_CORNER_HZ = 2000.0
#: Standard deviation of kc1.1 along a bar, fraction (estimate): the specific force scales with the material's
#: strength, and the hardness of one bar of normalised C45 varies by a few HB about its ~200 HB (EN 10083-2 allows
#: 170-210 HB between deliveries); 2 % is that spread within one bar.
V2_HARDNESS_SIGMA = 0.02


def default_params(version: int = 0) -> TurningParams:
    """The default parameter set of rig ``version`` at the default cutting condition.

    ``version=0``: the paper's idealised rig (``Turning-v0``): an ideal, oversized valve, no stops, no sensor
    filter, no latency. ``version=1``: the realistic rig (``Turning-v1``, the recommended one): the same passive
    machine with a micro servovalve sized for micrometre vibration (:data:`V1_K_Q`, :data:`V1_U_MAX`), its
    threshold and hysteresis, cylinder end stops, the accelerometer's anti-aliasing filter and one control period
    of latency (the ``V1_*`` constants name their sources); its bar has two bending modes in the plant
    (:data:`V1_BAR_MODES`: used at a tool position, ``lathe_env.workpiece.bar_at``).

    Default condition (both): 1500 rpm (cutting speed 188 m/min at D = 40 mm) and a width of cut of 0.2447 mm,
    1.3 x the analytic passive stability limit b_lim(1500 rpm) = 0.1882 mm, so the passive system chatters and a
    good controller has room to stabilise it (``lathe_env.stability.b_lim``).

    ``version=2``: the realistic rig with the cutting process as it is (``Turning-v2``): the Kienzle force law, a
    random force variation of 5 % (:data:`V2_FORCE_SIGMA`) and a hardness variation along the bar
    (:data:`V2_HARDNESS_SIGMA`); the same width of cut, 1.26 x the passive limit of the Kienzle law's tangent.
    """
    if isinstance(version, bool) or version not in VERSIONS:
        raise ValueError(f"version must be one of {VERSIONS}, got {version!r}")
    if version == 0:
        return TurningParams()
    cut = CutParams()
    if version == 2:
        cut = CutParams(
            force_law="kienzle",
            force_sigma=V2_FORCE_SIGMA,
            force_corner_hz=V2_FORCE_CORNER_HZ,
            hardness_sigma=V2_HARDNESS_SIGMA,
        )
    return TurningParams(
        valve=ValveParams(u_max=V1_U_MAX, threshold=V1_THRESHOLD, hysteresis=V1_HYSTERESIS),
        hydraulic=HydraulicParams(K_q=V1_K_Q, stroke_max=V1_STROKE_MAX),
        cut=cut,
        sensor=SensorParams(aa_cutoff_hz=V1_AA_CUTOFF_HZ),
        sim=SimParams(latency_steps=V1_LATENCY_STEPS),
        bar=BarParams(n_modes=V1_BAR_MODES),
        version=version,
    )
