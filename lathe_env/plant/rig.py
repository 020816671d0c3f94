r"""What a rig is: one object that holds a plant, its sensors, the observations built from them and its info signals.

A :class:`Rig` is what :func:`lathe_env.plant.rigs.rig_for` resolves from the parameters, once: the plant the
integrator runs (one per number of bar modes, :class:`~lathe_env.plant.rules.Plant`), the sensor channels a
controller reads (:class:`Channel`: the plant signal it reads, its scale, its noise field), the observation
layouts the environments offer (``"measured"``: the channels with their history; ``"full"``: the state,
:class:`StateColumn`), and the signals of the step info. Everything that differs between rigs is read from here;
controllers and tools decode observations through :meth:`Rig.decode` (named SI signals), never by index.

Observation scales: a channel's observed value is ``(signal + noise) / scale`` (clipped to ``+-OBS_BOUND``), so
``signal = observed * scale`` (:meth:`Rig.decode`). The scales are the typical sizes of the signals in a cut.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from lathe_env.params import TurningParams
from lathe_env.plant.rules import Plant

__all__ = [
    "ACC_SCALE",
    "OBS_BOUND",
    "PLAY_SCALE",
    "POS_SCALE",
    "STROKE_SCALE",
    "VEL_SCALE",
    "Channel",
    "Rig",
    "StateColumn",
    "constant",
    "current_scale",
]

FloatArray = NDArray[np.float64]

#: Observation scales (value that maps to 1.0). Accelerations: 10 um at 500 Hz is about 100 m/s^2.
ACC_SCALE = 100.0  # m/s^2
#: Observation scale of a position [m]: 10 um.
POS_SCALE = 1e-5
#: Observation scale of a velocity [m/s]: 10 um at about 160 Hz.
VEL_SCALE = 1e-2
#: Observation scale of the cylinder's stroke [m]: the eliminator drifts on the oil column whenever the valve is open.
STROKE_SCALE = 1e-3
#: Observation scale of the valve's play state (the spool command before the dead band) [fraction of rated current].
PLAY_SCALE = 0.1
#: Scaled observations are clipped to +-OBS_BOUND so the Box is finite; for the vibration signals that is 1 mm or
#: 1e4 m/s^2, beyond the damage limit.
OBS_BOUND = 100.0


def current_scale(p: TurningParams) -> float:
    """The coil current's observation scale [A]: ``u_max / R``, the steady current of the full voltage."""
    return p.valve.u_max / p.valve.R


@dataclass(frozen=True)
class _Constant:
    """A scale that does not depend on the parameters (a class, not a lambda: a rig, and a policy holding one,
    must pickle to the processes of :mod:`lathe_env.evaluation.parallel_search`)."""

    value: float

    def __call__(self, p: TurningParams) -> float:
        return self.value


def constant(value: float) -> Callable[[TurningParams], float]:
    """A scale that does not depend on the parameters."""
    return _Constant(float(value))


#: Where a channel's signal comes from: a column of the core's per-step output (a plant probe), a state of the
#: plant, or the action the env was just given (dimensionless, not scaled).
ChannelSource = Literal["output", "state", "action"]


@dataclass(frozen=True)
class Channel:
    """One sensor channel of a rig's ``"measured"`` observation.

    ``name`` is the signal's name as controllers read it (:meth:`Rig.decode`; also the input name of the linear
    laws, e.g. ``"a_meas"``, ``"i"``, ``"stroke"``); ``source`` and ``ref`` say what it reads (``"output"``: the
    plant probe ``ref``, a column of the core's output; ``"state"``: the state ``ref``; ``"action"``: the action
    just sent); ``scale(params)`` is the SI value that observes as 1.0; ``noise`` the field of
    ``params.sensor`` that holds its noise's standard deviation (SI; ``None``: noiseless). ``unit`` and
    ``description`` document it (the env's observation table).
    """

    name: str
    source: ChannelSource
    ref: str
    scale: Callable[[TurningParams], float]
    noise: str | None
    unit: str
    description: str


#: How a column of the ``"full"`` observation is computed from the state ``x`` (``a``, ``b`` state names):
#: ``"deviation"``: ``x[a] - x_eq[a]`` (0 when the plant has no state ``a``: an optional one, e.g. a second bar
#: mode); ``"relative"``: ``x[a] - x[b]``; ``"raw"``: ``x[a]`` (a signal state whose equilibrium is 0);
#: ``"surface"``: ``s(t - tau) - d_eq``; ``"play"``: the valve's play state.
ColumnKind = Literal["deviation", "relative", "raw", "surface", "play"]
#: The kinds' codes in the numba observer (:mod:`lathe_env.envs.observe`).
COLUMN_CODES: Mapping[str, int] = {"deviation": 0, "relative": 1, "raw": 2, "surface": 3, "play": 4}
#: The channel sources' codes in the numba observer.
SOURCE_CODES: Mapping[str, int] = {"output": 0, "state": 1, "action": 2}


@dataclass(frozen=True)
class StateColumn:
    """One column of a rig's ``"full"`` observation: ``value / scale(params)`` with ``value`` by ``kind``
    (:data:`ColumnKind`) from the states ``a`` and ``b``."""

    name: str
    kind: ColumnKind
    scale: Callable[[TurningParams], float]
    a: str = ""
    b: str = ""
    unit: str = ""


@dataclass(frozen=True, eq=False)
class Rig:
    """A rig: its plants, sensors, observation layouts and info signals (module docstring).

    ``plants`` maps the bar's number of modes (``params.bar.n_modes``) to the plant the integrator runs;
    ``sensors`` are the channels of the ``"measured"`` observation, one block of them per step of its history
    (newest first); ``full`` are the columns of the ``"full"`` observation, followed by the actions of the last
    ``history`` steps when ``full_action_history``. ``acceleration`` names the channel of the workpiece's
    acceleration (the paper's controller's feedback: unfiltered on the ideal rig). ``along_bar``: the rig models
    the bar along its length (the tool's position sets the workpiece's modes, and protocols run positions).
    ``observation_summary`` says in a few words what the measured observation holds (the benchmark's protocol
    text). ``min_history_is_latency``: the measured history must hold every command not yet applied
    (``history >= sim.latency_steps``).
    """

    version: int
    name: str
    description: str
    #: what the ``"measured"`` observation holds, in a few words (the benchmark's protocol text)
    observation_summary: str
    plants: Mapping[int, Plant]
    sensors: tuple[Channel, ...]
    full: tuple[StateColumn, ...]
    full_action_history: bool = False
    #: the channel that measures the workpiece's acceleration at the cut (what the paper's controller feeds back)
    acceleration: str = "a_w"
    along_bar: bool = False
    min_history_is_latency: bool = False
    #: the cutting process of version 2 (:mod:`lathe_env.plant.process`): the Kienzle law, the random force, the
    #: material along the bar; ``False``: the paper's linear, deterministic cut
    cutting_process: bool = False

    def __post_init__(self) -> None:
        names = [c.name for c in self.sensors]
        if len(set(names)) != len(names):
            raise ValueError(f"rig {self.name}: sensor names must be unique, got {names}")
        if self.acceleration not in names:
            raise ValueError(f"rig {self.name}: its acceleration channel {self.acceleration!r} is not among {names}")

    # ------------------------------------------------------------------------------------------ what it has
    def plant(self, n_modes: int) -> Plant:
        """The plant of a bar with ``n_modes`` bending modes."""
        if n_modes not in self.plants:
            raise ValueError(f"rig {self.name} has no plant with bar.n_modes = {n_modes}; known: {sorted(self.plants)}")
        return self.plants[n_modes]

    @property
    def sensor_names(self) -> tuple[str, ...]:
        """The names of the measured channels that read the plant (the action echo excluded), in order."""
        return tuple(c.name for c in self.sensors if c.source != "action")

    @property
    def noise_fields(self) -> tuple[str, ...]:
        """The ``params.sensor`` fields of the noisy channels, in channel order (the noise draws' columns)."""
        return tuple(c.noise for c in self.sensors if c.noise is not None)

    def channel(self, name: str) -> Channel:
        """The measured channel ``name``."""
        for c in self.sensors:
            if c.name == name:
                return c
        raise ValueError(f"rig {self.name} has no sensor channel {name!r}; it has {[c.name for c in self.sensors]}")

    def n_signals(self, obs: str, history: int) -> int:
        """Length of an observation of layout ``obs`` (``"measured"`` or ``"full"``) without the programmed
        condition."""
        if obs == "measured":
            return len(self.sensors) * history
        if obs == "full":
            return len(self.full) + (history if self.full_action_history else 0)
        raise ValueError(f"obs must be 'measured' or 'full', got {obs!r}")

    def channel_scales(self, p: TurningParams) -> FloatArray:
        """The measured channels' scales for parameters ``p`` (SI per observed unit), in channel order."""
        return np.array([c.scale(p) for c in self.sensors])

    def full_scales(self, p: TurningParams) -> FloatArray:
        """The full observation's column scales for parameters ``p``, in column order."""
        return np.array([c.scale(p) for c in self.full])

    # ------------------------------------------------------------------------------------------ decoding
    def decode(
        self, observation: NDArray[np.floating], params: TurningParams, history: int = 1
    ) -> dict[str, FloatArray]:
        """The named SI signals of ``"measured"`` observations ``(n, obs_dim)`` (or one, ``(obs_dim,)``) of this
        rig with parameters ``params``: ``{channel name: (n, history) array}`` of the ``history`` newest steps,
        newest first (column 0 is now), each ``observed * scale`` (the action echo as sent, in action units).
        Entries after them (older steps, the programmed condition of ``observe_condition``) are not read.

        Raises ``ValueError`` when the observation is too short for ``history`` steps of this rig's channels (a
        ``"full"`` observation or another rig's)."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim == 1:
            obs = obs[None, :]
        n_ch = len(self.sensors)
        if obs.ndim != 2 or obs.shape[1] < n_ch * history:
            raise ValueError(
                f"observation must be (n_envs, obs_dim >= {n_ch * history}) of the {self.name} rig's 'measured' "
                f"kind ({', '.join(c.name for c in self.sensors)} per step, {history} step(s)), got shape {obs.shape}"
            )
        steps = obs[:, : history * n_ch].reshape(obs.shape[0], history, n_ch)
        scales = self.channel_scales(params)
        return {c.name: steps[:, :, j] * scales[j] for j, c in enumerate(self.sensors)}

    def decode_full(self, observation: NDArray[np.floating], params: TurningParams) -> dict[str, FloatArray]:
        """The named SI values of ``"full"`` observations ``(n, obs_dim)`` (or one): ``{column name: (n,)}``,
        each ``observed * scale`` (the state about the static equilibrium, the stroke and piston speed relative
        to the holder, ``s(t - tau) - d_eq``: :class:`StateColumn`), and with ``full_action_history`` the actions
        sent as ``"actions"`` ``(n, obs_dim - len(full))``, newest first. Values clipped at ``OBS_BOUND`` read as
        the bound."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim == 1:
            obs = obs[None, :]
        n_col = len(self.full)
        if obs.ndim != 2 or obs.shape[1] < n_col:
            raise ValueError(
                f"observation must be (n_envs, obs_dim >= {n_col}) of the {self.name} rig's 'full' kind, got shape "
                f"{obs.shape}"
            )
        scales = self.full_scales(params)
        out = {c.name: obs[:, j] * scales[j] for j, c in enumerate(self.full)}
        if self.full_action_history:
            out["actions"] = obs[:, n_col:]
        return out
