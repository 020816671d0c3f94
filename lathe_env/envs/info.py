"""The step info of the environments, every key listed once (:data:`STEP_INFO`), for one env or for a batch.

Each key reads one signal, by name: a state of the plant (``"state"``), a column of the core's per-step output
(``"output"``), or a per-env value the batch keeps (``"env"``: ``d_eq``, ``u``, ``t``, ``rpm``, ``b0``,
``position``; flags ``action_clipped``, ``non_finite``). ``vibration`` is ``d - d_eq``. Flags are True when their
output column is > 0 (a limit acted in any sub-step). All values in SI units (``TurningEnv`` documents them).
"""

from __future__ import annotations

from typing import Any, Literal

import numba
import numpy as np
from numpy.typing import NDArray

from lathe_env.params import TurningParams
from lathe_env.plant.columns import out_columns
from lathe_env.plant.kernel import compile_kernel
from lathe_env.plant.rules import Plant

__all__ = ["CORE_VALUES", "ENV_FLAGS", "ENV_VALUES", "STEP_INFO", "STEP_INFO_KEYS", "InfoPlan"]

Source = Literal["state", "output", "env", "core", "vibration"]

#: The per-env values and flags of the batch that the info reads (in these orders: :class:`InfoPlan`).
ENV_VALUES = ("d_eq", "rpm", "b0", "position")
#: ... and those of the physics core: the voltage applied [V] (with latency, an earlier command) and the time [s].
CORE_VALUES = ("u", "t")
#: ... and the per-env flags of the batch: the action was clipped to the action space, the state is not finite.
ENV_FLAGS = ("action_clipped", "non_finite")

#: Every key of the per-step ``info``: (key, source, signal name, is a flag). Every env has all of them at every
#: step.
STEP_INFO: tuple[tuple[str, Source, str, bool], ...] = (
    ("x_w", "state", "x_w", False),
    ("x_ct", "state", "x_ct", False),
    ("d", "output", "d", False),
    ("vibration", "vibration", "d", False),
    ("d_eq", "env", "d_eq", False),
    ("F_mp", "output", "F_mp", False),
    ("F_ext", "output", "F_ext", False),
    ("u", "core", "u", False),  # the voltage applied (with latency, an earlier command)
    ("i", "state", "i", False),
    ("x_v", "state", "x_v", False),
    ("P_L", "state", "P_L", False),
    ("in_cut", "output", "in_cut", True),
    ("cut_fraction", "output", "cut_fraction", False),
    ("t", "core", "t", False),
    ("action_clipped", "env", "action_clipped", True),
    ("spool_saturated", "output", "spool_saturated", True),
    ("pressure_saturated", "output", "pressure_saturated", True),
    ("at_end_stop", "output", "at_end_stop", True),
    ("stroke", "output", "stroke", False),
    ("non_finite", "env", "non_finite", True),
    ("rpm", "env", "rpm", False),
    ("b0", "env", "b0", False),
    ("position", "env", "position", False),
    ("surface", "output", "s", False),  # the height the tool leaves on the part [m] (lathe_env.evaluation.surface)
)
#: Keys of the per-step ``info``, in order.
STEP_INFO_KEYS = tuple(k for k, *_ in STEP_INFO)

_SRC = {"state": 0, "output": 1, "env": 2, "vibration": 3, "core": 4}


class InfoPlan:
    """:data:`STEP_INFO` resolved for a plant: each key's source and index (into the states, the output
    columns, :data:`ENV_VALUES` or :data:`ENV_FLAGS`)."""

    def __init__(self, plant: Plant, params: TurningParams) -> None:
        cols = out_columns(plant, params)
        states = plant.state_names
        num: list[tuple[str, int, int]] = []
        flags: list[tuple[str, int, int]] = []
        for key, src, name, is_flag in STEP_INFO:
            if src == "state":
                j = states.index(name)
            elif src in ("output", "vibration"):
                j = cols.index(name)
            elif src == "core":
                j = CORE_VALUES.index(name)
            else:
                j = (ENV_FLAGS if is_flag else ENV_VALUES).index(name)
            (flags if is_flag else num).append((key, _SRC[src], j))
        self.num_keys = tuple(k for k, _, _ in num)
        self.flag_keys = tuple(k for k, _, _ in flags)
        self._num = tuple((s, j) for _, s, j in num)
        self._flag = tuple((s, j) for _, s, j in flags)
        self.num_src = np.array([s for s, _ in self._num], dtype=np.int64)
        self.num_idx = np.array([j for _, j in self._num], dtype=np.int64)
        self.flag_src = np.array([s for s, _ in self._flag], dtype=np.int64)
        self.flag_idx = np.array([j for _, j in self._flag], dtype=np.int64)
        self._d_eq = ENV_VALUES.index("d_eq")
        self._one = self._make_one()
        self._fill: Any = None  # _fill compiled for the batch's argument types (on the first call)

    def _make_one(self) -> Any:
        """The function of :meth:`one`, written out as one dict display for this plan: the keys' sources are
        fixed per plant, and a display of indexed reads builds the info 2.5 x faster than a loop over the plan
        (measured: 3 us of a 16 us single-env step against 8 us); the same technique as
        :func:`collections.namedtuple`'s generated methods."""
        items = []
        src = dict(zip(self.num_keys, self._num, strict=True))
        fsrc = dict(zip(self.flag_keys, self._flag, strict=True))
        for key in STEP_INFO_KEYS:
            if key in src:
                s, j = src[key]
                read = f"o[{j}] - v[{self._d_eq}]" if s == 3 else f"{'xovvc'[s]}[{j}]"
                items.append(f"{key!r}: {read}")
            else:
                s, j = fsrc[key]
                items.append(f"{key!r}: " + (f"o[{j}] > 0.0" if s == 1 else f"f[{j}]"))
        return eval("lambda x, o, v, c, f: {" + ", ".join(items) + "}")  # built from the plan's own names and ints

    def one(
        self, x: list[float], out: list[float], values: list[float], core: list[float], flags: list[bool]
    ) -> dict[str, Any]:
        """The info of one env from its state, output row, :data:`ENV_VALUES`, :data:`CORE_VALUES` and
        :data:`ENV_FLAGS` (lists of Python scalars), in :data:`STEP_INFO_KEYS` order."""
        info: dict[str, Any] = self._one(x, out, values, core, flags)
        return info

    def batch(
        self, x: NDArray[np.float64], out: NDArray[np.float64], values: NDArray[np.float64], flags: NDArray[np.bool_],
        u: NDArray[np.float64], t: NDArray[np.float64],
    ) -> dict[str, NDArray[Any]]:  # fmt: skip
        """The infos of all envs as arrays ``(n,)`` (Gymnasium's batched info, without the masks), from the
        states, the output, the rows of :data:`ENV_VALUES` ``(4, n)`` and :data:`ENV_FLAGS` ``(2, n)``, and the
        core's voltages ``u`` and times ``t`` (:data:`CORE_VALUES`). One
        numba call fills them all (building 23 arrays one by one costs more than the physics step of a few
        hundred envs); each key gets a row of one fresh block."""
        n = x.shape[0]
        num = np.empty((len(self.num_keys), n))
        flag = np.empty((len(self.flag_keys), n), dtype=np.bool_)
        args = (
            x, out, values, flags, u, t, self.num_src, self.num_idx, self.flag_src, self.flag_idx, self._d_eq, num,
            flag,
        )  # fmt: skip
        if self._fill is None:
            # the entry point for these exact types skips numba's typing of the tuples on every call
            self._fill = compile_kernel(_fill, args)
        self._fill(*args)
        info = dict(zip(self.num_keys, num, strict=True))
        info.update(zip(self.flag_keys, flag, strict=True))
        return info


@numba.njit(cache=True)
def _fill(
    x: NDArray[np.float64],
    out: NDArray[np.float64],
    values: NDArray[np.float64],
    flags: NDArray[np.bool_],
    u: NDArray[np.float64],
    t: NDArray[np.float64],
    num_src: NDArray[np.int64],
    num_idx: NDArray[np.int64],
    flag_src: NDArray[np.int64],
    flag_idx: NDArray[np.int64],
    d_eq_row: int,
    num: NDArray[np.float64],
    flag: NDArray[np.bool_],
) -> None:
    """Row ``r`` of ``num`` from source ``num_src[r]`` (0 state, 1 output, 2 env value, 3 output - d_eq) at
    ``num_idx[r]``; row ``r`` of ``flag`` from ``flag_src[r]`` (1: output column > 0, else an env flag)."""
    n = x.shape[0]
    for r in range(num_src.shape[0]):
        s = num_src[r]
        j = num_idx[r]
        if s == 0:
            for e in range(n):
                num[r, e] = x[e, j]
        elif s == 1:
            for e in range(n):
                num[r, e] = out[e, j]
        elif s == 2:
            for e in range(n):
                num[r, e] = values[j, e]
        elif s == 4:
            c = u if j == 0 else t
            for e in range(n):
                num[r, e] = c[e]
        else:
            for e in range(n):
                num[r, e] = out[e, j] - values[d_eq_row, e]
    for r in range(flag_src.shape[0]):
        j = flag_idx[r]
        if flag_src[r] == 1:
            for e in range(n):
                flag[r, e] = out[e, j] > 0.0
        else:
            for e in range(n):
                flag[r, e] = flags[j, e]
