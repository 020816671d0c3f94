"""The batch of machines: :class:`TurningCore` holds ``n_envs`` plants, each with its own parameters, and
advances all of them with one call into the kernel (:mod:`lathe_env.plant.kernel`) per control step.

It is the only place where time advances; the environments (:mod:`lathe_env.envs`), the rollouts and the
stability maps all step a :class:`TurningCore`. It does not know which plant it runs: the plant is a
:class:`~lathe_env.plant.rules.Plant` (default: the rig's, :func:`lathe_env.plant.rigs.plant_for`).
"""

from __future__ import annotations

import math
import statistics
import time
from collections import OrderedDict
from typing import Any, Literal, overload

import numpy as np
from numpy.typing import NDArray

from lathe_env.params import TurningParams
from lathe_env.plant import kernel
from lathe_env.plant.columns import COMMON_COLUMNS, OUT, out_columns
from lathe_env.plant.maps import KERNEL_SCALARS, Discretisation, discretise
from lathe_env.plant.normals import seed_state, standard_normal
from lathe_env.plant.process import sampled_sigma
from lathe_env.plant.rigs import plant_for, rig_for
from lathe_env.plant.rules import Plant

__all__ = ["COMMON_COLUMNS", "OUT", "PARALLEL_MIN_ENVS", "StartMode", "TurningCore", "out_columns", "simulate"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
#: The starts of :meth:`TurningCore.reset` by name: ``"entry"`` (at rest, entering the cut) or ``"steady"``.
StartMode = Literal["entry", "steady"]

#: Batches at least this large may be stepped on all of numba's threads (``numba.set_num_threads``); smaller ones
#: run on one, where waking the threads costs more than it saves. Either way the result is the same bit for bit.
PARALLEL_MIN_ENVS = 16
#: In ``parallel=None`` (auto) mode the kernel not in use is re-timed in a burst of steps every this many steps
#: at least, so that a kernel which became faster (the other cores went idle) is noticed ...
_PROBE_EVERY = 64
#: ... and at most as often as keeps the bursts' cost to this share of the stepping time, so that watching a
#: much slower kernel (the threads on busy cores) costs little.
_PROBE_SHARE = 0.02
#: A burst ends early when a warm step of it takes this many times the other kernel's step.
_ABORT_FACTOR = 3.0
#: Consecutive steps of a timing burst of the other kernel.
_PROBE_BURST = 8
#: The threaded kernel is used only when its time per step is below this fraction of the serial kernel's.
_THREADED_MARGIN = 0.9
#: The serial and the threaded kernel.
_KERNELS = (kernel.step_serial, kernel.step_parallel)


class TurningCore:
    """``n_envs`` independent machines advanced together (batch-first state ``x[env, state]``).

    Each env has its own :class:`TurningParams` (set with :meth:`set_params`); discretisations are cached per
    parameter set, so switching between a few conditions costs one matrix exponential each, once. All envs of a
    core run the same rig version (its plant, :func:`lathe_env.plant.rigs.plant_for`, unless ``plant`` is
    given). With ``sim.latency_steps = L`` the voltage given to :meth:`step` acts ``L`` control steps later (the
    DAC is written at the next sample); until then the amplifier holds the earlier commands (0 after a reset).

    Attributes: ``arrays``, the kernel's argument (:class:`lathe_env.plant.kernel.KernelArrays`), and each of its
    fields under its own name (the same arrays; their docs are the fields'), among them ``x`` (n, n_states)
    state, ``F`` (n,) cutting force now [N], ``buf`` (n, L) ring buffer of the surface [m], ``t`` (n,) time since
    reset [s], ``pars`` (n,) the kernel's scalars (:data:`lathe_env.plant.maps.KERNEL_SCALARS`, by name), ``u``
    (n,) the voltage applied [V], ``out`` (n, n_columns) the last step's output (:class:`OUT`,
    :func:`out_columns`); and ``x_eq`` (n, n_states), each env's static equilibrium of steady cutting.
    """

    _CACHE_SIZE = 256

    # The fields of ``arrays`` as attributes (set by _bind), declared for the type checker.
    arrays: kernel.KernelArrays
    dims: tuple[int, ...]
    core_dims: tuple[int, ...]
    ext: tuple[int, ...]
    proc: tuple[int, ...]
    x: FloatArray
    F: FloatArray
    w_in: FloatArray
    buf: FloatArray
    k: IntArray
    t: FloatArray
    PhiT: FloatArray
    G: FloatArray
    probe_C: FloatArray
    probe_D: FloatArray
    lim_state: IntArray
    lim_rate: IntArray
    lim_lo: FloatArray
    lim_hi: FloatArray
    d_states: IntArray
    ext_idx: IntArray
    pars: NDArray[np.void]
    play: FloatArray
    u: FloatArray
    out: FloatArray
    proc_state: FloatArray
    rng: NDArray[np.uint64]

    def __init__(
        self,
        n_envs: int,
        params: TurningParams | list[TurningParams],
        parallel: bool | None = None,
        plant: Plant | None = None,
    ) -> None:
        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        if parallel not in (None, True, False):
            raise ValueError(f"parallel must be None (auto), True or False, got {parallel!r}")
        self.n_envs = n_envs
        plist = params if isinstance(params, list) else [params] * n_envs
        if len(plist) != n_envs:
            raise ValueError(f"got {len(plist)} parameter sets for {n_envs} envs")
        for q in plist:
            if not isinstance(q, TurningParams):
                raise ValueError(f"params must be a TurningParams, got {type(q).__name__}")
        versions = sorted({q.version for q in plist})
        if len(versions) > 1:
            raise ValueError(f"all envs of a batch must run the same rig version, got versions {versions}")
        modes = sorted({q.bar.n_modes for q in plist})
        if len(modes) > 1:
            raise ValueError(f"all envs of a batch must have the same bar.n_modes, got {modes}")
        plant = plant_for(plist[0]) if plant is None else plant
        self.plant = plant
        #: ``True``: step on numba's threads; ``False``: on one; ``None`` (auto, for ``n_envs >=
        #: PARALLEL_MIN_ENVS``): time both and use the faster. On a machine whose cores are busy with other work,
        #: a thread pool that waits for a descheduled thread can be 30x slower than one thread (measured with
        #: OpenMP's default spin-waiting), so neither choice is right everywhere.
        self.parallel = parallel
        self._kernel_s = [math.inf, math.inf]  # smoothed wall time per step of the serial, parallel kernel
        self._calls = 0
        self._next_probe = 0
        self._burst_kernel = 0  # the kernel being timed in a burst of _burst_left more steps
        self._burst_left = 0
        self._burst_s: list[float] = []
        #: the serial and the threaded kernel compiled for this core's argument types (None: not yet)
        self._compiled: list[Any] = [None, None]
        self._cache: OrderedDict[TurningParams, Discretisation] = OrderedDict()
        N = n_envs  # rows of every per-env array
        ns = plant.n_states
        valve, stop = plant.valve(plist[0]), plant.stop(plist[0])
        ext = valve is not None or stop is not None  # the plant has nonlinear stages (a valve stage, end stops)
        n_probe = len(plant.probes)
        clamps = plant.limits(plist[0])
        n_maps, n_rows = (4, 2 * kernel.N_EXT_ROWS) if ext else (2, kernel.N_MAP_ROWS)
        # the row dimension padded to a multiple of 4 (the kernel's blocks of four rows then load aligned vectors:
        # 14 rows unpadded ran 8 % slower, measured); the padding stays zero
        npad = -(-ns // 4) * 4
        #: the cutting process of rig version 2: the force noise's normal numbers, one stream per env (seeded by
        #: :meth:`seed_force_noise`; by default env ``e``'s seed is ``e``); ``False``: the linear cut
        self.has_process = rig_for(plist[0]).cutting_process
        # the kernel's arrays, each also this core's attribute of the same name (_bind); set_params fills the
        # per-env maps, probes, limits and scalars, reset the state
        self._bind(
            kernel.KernelArrays(
                dims=(0,) * ns,
                core_dims=(0,) * (ns if plant.n_core is None else plant.n_core),
                ext=(0,) if ext else (),
                proc=(0,) if self.has_process else (),
                x=np.zeros((N, ns)),
                F=np.zeros(N),
                w_in=np.zeros(N),
                buf=np.zeros((N, 4)),  # grown by set_params to the longest delay
                k=np.zeros(N, dtype=np.int64),
                t=np.zeros(N),
                PhiT=np.zeros((N, n_maps, ns, npad)),
                G=np.zeros((N, n_rows, npad)),
                probe_C=np.zeros((N, n_probe, ns)),
                probe_D=np.zeros((N, n_probe)),
                lim_state=np.array([q.state for q in clamps], dtype=np.int64),
                lim_rate=np.array([q.rate for q in clamps], dtype=np.int64),
                lim_lo=np.zeros((N, len(clamps))),
                lim_hi=np.zeros((N, len(clamps))),
                d_states=np.array(plant.d_states, dtype=np.int64),
                ext_idx=np.array(
                    [valve.source if valve else 0, stop.a if stop else 0, stop.b if stop else 0], dtype=np.int64
                ),
                pars=np.zeros(N, dtype=KERNEL_SCALARS),
                play=np.zeros(N),
                u=np.zeros(N),
                out=np.zeros((N, len(out_columns(plant, plist[0])))),
                proc_state=np.zeros((N, len(kernel.PROC_STATE))),
                rng=np.array([seed_state(e) for e in range(N)], dtype=np.uint64),
            )
        )
        self.x_eq = np.zeros((N, ns))
        #: each env's material factor on the cutting force (rig version 2, :meth:`set_kc_factor`; 1: nominal)
        self.kc_factor = np.ones(N)
        #: commands waiting for the DAC, oldest first (n, latency_steps) [V]
        self.pending = np.zeros((N, max(q.sim.latency_steps for q in plist)))
        self._latency = np.array([q.sim.latency_steps for q in plist], dtype=np.int64)
        self._u_now = np.zeros(N)
        self.params: list[TurningParams] = list(plist)
        for e, pe in enumerate(plist):
            self.set_params(e, pe)

    @property
    def eps(self) -> FloatArray:
        """The cutting force's random variation now [1], (n,) (rig version 2; zeros without the process): a view."""
        return self.proc_state[:, kernel.PROC_STATE.eps]

    @property
    def u_max(self) -> FloatArray:
        """Amplifier limit of each env [V], shape (n_envs,)."""
        return np.asarray(self.pars["u_max"])  # a view of the kernel's scalars (derived, not a second copy)

    def discretisation(self, p: TurningParams) -> Discretisation:
        """The (cached) discretisation of ``p``."""
        disc = self._cache.get(p)
        if disc is None:
            disc = discretise(p, self.plant)
            self._cache[p] = disc
            if len(self._cache) > self._CACHE_SIZE:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(p)
        return disc

    def set_params(self, e: int, p: TurningParams, kc_factor: float | None = None) -> None:
        """Give env ``e`` the parameters ``p`` (takes effect now; call :meth:`reset` after); ``kc_factor``: its
        bar's material factor with them (:meth:`set_kc_factor`; ``None``: the one it has)."""
        if not isinstance(p, TurningParams):
            raise ValueError(f"params must be a TurningParams, got {type(p).__name__}")
        if p.version != self.params[e].version:
            raise ValueError(
                f"env {e} runs rig version {self.params[e].version}; parameters of version {p.version} need a "
                "batch of their own"
            )
        if p.bar.n_modes != self.params[e].bar.n_modes:
            raise ValueError(
                f"env {e} runs a bar of {self.params[e].bar.n_modes} mode(s); parameters with bar.n_modes = "
                f"{p.bar.n_modes} need a batch of their own"
            )
        if p.sim.latency_steps > self.pending.shape[1]:
            grown = np.zeros((self.n_envs, p.sim.latency_steps))
            grown[:, : self.pending.shape[1]] = self.pending
            self.pending = grown
        self._latency[e] = p.sim.latency_steps
        disc = self.discretisation(p)
        self.params[e] = p
        ns = self.plant.n_states
        if self.ext:
            rows = kernel.EXT_ROWS
            for b, maps in enumerate(disc.blocks):
                self.PhiT[e, 2 * b, :, :ns] = maps.Phi.T
                self.PhiT[e, 2 * b + 1, :, :ns] = maps.Phi_c.T
                r = b * kernel.N_EXT_ROWS
                self.G[e, r + rows.gcmd, :ns] = maps.g_cmd
                self.G[e, r + rows.gcmd_c, :ns] = maps.g_cmd_c
                self._set_input_rows(e, r, maps)
        else:
            self.PhiT[e, 0, :, :ns] = disc.Phi.T
            self.PhiT[e, 1, :, :ns] = disc.Phi_c.T
            self._set_input_rows(e, 0, disc)
        self.probe_C[e] = disc.probe_C
        self.probe_D[e] = disc.probe_D
        self.lim_lo[e] = disc.limit_lo
        self.lim_hi[e] = disc.limit_hi
        if kc_factor is not None:
            self._check_kc_factor(kc_factor)
            self.kc_factor[e] = kc_factor
        self._set_scalars(e, disc)
        need = int(disc.scalars["delay_n"]) + 4
        if need > self.buf.shape[1]:
            # Grow the ring buffer for everybody (rare: a slower spindle than seen so far); keep each env's history.
            new = np.zeros((self.n_envs, need))
            for i in range(self.n_envs):
                new[i] = self._unrolled_history(i, need)
            self._bind(self.arrays._replace(buf=new))
            self.k[:] = need - 1

    def set_kc_factor(self, e: int, factor: float) -> None:
        """The material of env ``e``'s bar where the tool cuts: the cutting force (the Kienzle law, or the linear
        law's ``k_s``) times ``factor`` (rig version 2, :class:`lathe_env.plant.process.HardnessProfile`), and the
        static equilibrium with it; kept through :meth:`set_params` until set again. The tangent map stays the
        nominal parameters' (a bar's factor is within a few per cent): the difference is part of the force's rest
        beyond the tangent, as the random variation is, so a new factor costs no new discretisation."""
        self._check_kc_factor(factor)
        self.kc_factor[e] = factor
        self._set_scalars(e, self.discretisation(self.params[e]))

    def _check_kc_factor(self, factor: float) -> None:
        if not self.has_process:
            raise ValueError("a material factor needs the cutting process of rig version 2")
        if not (math.isfinite(factor) and factor > 0):
            raise ValueError(f"the material factor must be finite and > 0, got {factor!r}")

    def _set_scalars(self, e: int, disc: Discretisation) -> None:
        """Env ``e``'s kernel scalars and static equilibrium from its discretisation, the noise-free force law and
        the equilibrium scaled by its material factor (the equilibrium is linear in the static force: valve
        closed)."""
        self.pars[e] = disc.scalars
        self.x_eq[e] = disc.x_eq
        f = float(self.kc_factor[e])
        if f != 1.0:
            for name in ("kz_b", "kz_f0", "d_eq"):
                self.pars[e][name] *= f
            self.x_eq[e] *= f

    def _set_input_rows(self, e: int, r: int, m: Any) -> None:
        """Env ``e``'s six input rows from row ``r`` on (:data:`lathe_env.plant.kernel.MAP_ROWS`), from the maps
        ``m`` (a :class:`Discretisation` or one of its contact blocks): the quadratic hold of the delayed input as
        the weights of its three samples."""
        rows = kernel.MAP_ROWS
        ns = self.plant.n_states
        self.G[e, r + rows.gu, :ns] = m.g_u
        self.G[e, r + rows.g01, :ns] = m.g_0 - m.g_1
        self.G[e, r + rows.guc, :ns] = m.g_uc
        self.G[e, r + rows.gw0, :ns] = m.g_c0 - 3.0 * m.g_c1 + 2.0 * m.g_c2
        self.G[e, r + rows.gwm, :ns] = 4.0 * m.g_c1 - 4.0 * m.g_c2
        self.G[e, r + rows.gw1, :ns] = -m.g_c1 + 2.0 * m.g_c2

    def _unrolled_history(self, e: int, length: int) -> FloatArray:
        """The last ``length`` stored surface values of env ``e``, oldest first (zero-padded)."""
        L = self.buf.shape[1]
        m = min(L, length)
        idx = (self.k[e] - np.arange(m)[::-1]) % L
        hist = np.zeros(length)
        hist[length - m :] = self.buf[e, idx]
        return hist

    def state(self, e: int) -> FloatArray:
        """The state of env ``e``, shape (n_states,) (a view: writing to it changes the env)."""
        return self.x[e]

    def d_eq(self, e: int | slice = slice(None)) -> FloatArray | float:
        """Static relative displacement of steady cutting [m]."""
        if isinstance(e, slice):
            return np.asarray(self.pars["d_eq"][e])
        return float(self.pars["d_eq"][e])

    def reset(self, e: int, start: StartMode = "entry", perturbation: float = 0.0) -> None:
        """Start env ``e`` afresh at ``t = 0``.

        ``"entry"``: everything at rest and undeflected, the uncut surface ahead (``s = 0`` for the past
        revolution), and the tool enters the cut at ``t = 0`` with the full chip ``a0`` (the paper's Fig. 8).
        ``"steady"``: the static equilibrium of steady cutting, with the workpiece displaced by ``perturbation``
        [m] (the first of ``plant.d_states`` only) and the surface history consistent with it: the last revolution
        was cut at ``s = d_eq + perturbation``, so the chip is ``a0`` at ``t = 0`` and the history has no jump. (A
        jump at ``t = 0`` would come back one revolution later as a step in the force that a fixed-step method
        resolves only to first order.)
        """
        if not math.isfinite(perturbation):
            raise ValueError(f"perturbation must be finite, got {perturbation!r}")
        pe = self.pars[e]
        self.t[e] = 0.0
        self.play[e] = 0.0
        self.pending[e] = 0.0
        L = self.buf.shape[1]
        self.k[e] = L - 1
        if start == "entry":
            self.x[e] = 0.0
            self.buf[e] = 0.0
        elif start == "steady":
            self.x[e] = self.x_eq[e]
            self.x[e, self.d_states[0]] += perturbation
            self.buf[e] = pe["d_eq"] + perturbation
        else:
            raise ValueError(f"start must be 'entry' or 'steady', got {start!r}")
        s_del = float(kernel.delayed_one(self.buf, self.k, self.pars, e))
        d = self.x[e, self.d_states[0]] - self.x[e, self.d_states[1]]
        self.F[e] = pe["kc"] * max(0.0, pe["a0"] - d + s_del)
        self.w_in[e] = pe["kc"] * (pe["a0"] + s_del)
        self.buf[e, self.k[e] % L] = min(d, s_del + pe["a0"])
        if self.has_process:
            # the process starts in its stationary state: eps ~ N(0, s^2), the first number of the env's stream
            one = np.empty(1)
            standard_normal(self.rng, e, one)
            eps = sampled_sigma(self.params[e]) * float(one[0])
            chip = pe["a0"] - d + s_del
            fk = pe["kz_b"] * chip ** pe["kz_e"] if chip > 0.0 else 0.0
            self.proc_state[e] = (eps, chip, fk)
            self.F[e] = (1.0 + eps) * fk

    def seed_force_noise(self, e: int, seed: int | np.random.SeedSequence) -> None:
        """Seed env ``e``'s force noise (the cutting process of rig version 2; a no-op without it): its stream of
        normal numbers starts afresh (:func:`lathe_env.plant.normals.seed_state`). Call before :meth:`reset`."""
        if self.has_process:
            self.rng[e] = seed_state(seed)

    def probe(self, name: str, e: int) -> float:
        """The plant's probe ``name`` (a sensor signal or force, e.g. ``"a_w"``) of env ``e`` now."""
        q = self.plant.probes.index(name)
        return float(self.probe_C[e, q] @ self.x[e] + self.F[e] * self.probe_D[e, q])

    @overload
    def workpiece_acceleration(self, e: None = None) -> FloatArray: ...
    @overload
    def workpiece_acceleration(self, e: int) -> float: ...
    def workpiece_acceleration(self, e: int | None = None) -> FloatArray | float:
        """x_w'' [m/s^2] at the current time (what the accelerometer measures): of env ``e``, or of all, (n,)."""
        if e is not None:
            return self.probe("a_w", e)
        q = self.plant.probes.index("a_w")
        return np.einsum("ij,ij->i", self.probe_C[:, q], self.x) + self.F * self.probe_D[:, q]

    @overload
    def delayed_surface(self, e: None = None) -> FloatArray: ...
    @overload
    def delayed_surface(self, e: int) -> float: ...
    def delayed_surface(self, e: int | None = None) -> FloatArray | float:
        """s(t - tau) [m] at the current time: of env ``e``, or of all, shape (n,)."""
        if e is not None:
            return float(kernel.delayed_one(self.buf, self.k, self.pars, e))
        res = np.empty(self.n_envs)
        kernel.delayed_all(self.buf, self.k, self.pars, res)
        return res

    def step(self, u: FloatArray) -> FloatArray:
        """Advance all envs one control step with voltages ``u`` (n,) [V], clipped to ``+-u_max`` (the voltages
        applied are in ``self.u`` after the call: with latency, the commands of ``sim.latency_steps`` steps ago).

        Returns the output array (n, ``n_columns``) (:class:`OUT`; a view reused by the next call: copy to keep).
        """
        n = self.n_envs
        u_in = np.ascontiguousarray(u, dtype=np.float64)  # the compiled kernel takes exactly this type
        if u_in.shape != (n,):
            raise ValueError(f"u must have shape ({n},), got {u_in.shape}")
        if self.pending.shape[1]:
            u_in = self._delay(u_in)
        args = (self.arrays, u_in)  # the arrays are fixed; only the voltages change per call
        if self.parallel is False or (self.parallel is None and n < PARALLEL_MIN_ENVS):
            self._kernel(0, args)(*args)
        elif self.parallel:
            self._kernel(1, args)(*args)
        else:
            self._auto_step(args)
        return self.out

    def _delay(self, u: FloatArray) -> FloatArray:
        """The voltages that reach the amplifier now: each env's command of ``latency_steps`` steps ago."""
        kernel.delay_commands(u, self.pending, self._latency, self._u_now)
        return self._u_now

    def _bind(self, arrays: kernel.KernelArrays) -> None:
        """Make ``arrays`` the kernel's argument, each of its fields this core's attribute of the same name (plain
        attributes, not properties: ``core.x`` is read in every env step, and a property costs several times an
        attribute lookup). Called again whenever a field is replaced (the ring buffer grows): an array must not
        be rebound any other way."""
        self.arrays = arrays
        vars(self).update(arrays._asdict())

    def _kernel(self, which: int, args: tuple[Any, ...]) -> Any:
        """The serial (0) or threaded (1) kernel, compiled for these arguments' types before its first use (the
        arguments are this core's own arrays and the voltages made C-contiguous float64 by :meth:`step`, so
        their types never change: :func:`lathe_env.plant.kernel.compile_kernel`)."""
        fn = self._compiled[which]
        if fn is None:
            fn = self._compiled[which] = kernel.compile_kernel(_KERNELS[which], args)
        return fn

    def _auto_step(self, args: tuple[Any, ...]) -> None:
        """One step with the kernel that has been faster lately, or with the other to re-time it.

        The other kernel is timed over a burst of :data:`_PROBE_BURST` consecutive steps and judged by the median
        of its warm steps (the first two left out: a thread pool woken for one isolated step pays its wake-up,
        hundreds of microseconds, which says nothing about its speed in use; the median, not the fastest, because
        on a loaded machine the threaded kernel has rare fast steps between many slow ones). The threaded kernel
        must be faster by :data:`_THREADED_MARGIN` to be chosen: a wrong choice of it costs far more (a step waits
        for its slowest thread) than a wrong choice of the serial one.
        """
        t = self._kernel_s
        best = 1 if t[1] < _THREADED_MARGIN * t[0] else 0
        if not self._burst_left:
            self._calls += 1
            if math.isinf(t[1 - best]) or self._calls >= self._next_probe:
                self._burst_kernel, self._burst_left, self._burst_s = 1 - best, _PROBE_BURST, []
        which = self._burst_kernel if self._burst_left else best
        step = self._kernel(which, args)
        t0 = time.perf_counter()
        step(*args)
        dt = time.perf_counter() - t0
        if self._burst_left:
            burst = self._burst_s
            burst.append(dt)
            self._burst_left -= 1
            other = t[1 - which]
            if len(burst) > 2 and dt > _ABORT_FACTOR * other:
                self._burst_left = 0  # already far slower than the kernel in use: no need to see more
            if not self._burst_left:  # burst done: the median of its steps after the first two (the warm-up)
                t[which] = statistics.median(burst[2:]) if len(burst) > 2 else max(burst)
                # the next burst waits until the kernel in use has run long enough for this one's cost to be a
                # small share of the time (a slow kernel is probed rarely, a close one often)
                fast = min(t)
                wait = math.ceil(sum(burst) / (_PROBE_SHARE * fast)) if math.isfinite(fast) and fast > 0 else 0
                self._next_probe = self._calls + max(_PROBE_EVERY, wait)
        else:
            t[which] = dt if math.isinf(t[which]) else 0.8 * t[which] + 0.2 * dt


def simulate(
    params: TurningParams | list[TurningParams],
    duration: float,
    *,
    start: StartMode = "steady",
    perturbation: float = 1e-6,
    u: FloatArray | None = None,
) -> FloatArray:
    """Open-loop run of one or many machines; returns the per-control-step outputs ``(n_steps, n_envs, OUT.N)``.

    ``u`` [V] is ``(n_steps,)`` or ``(n_steps, n_envs)`` (default: 0, the passive system). All parameter sets
    must share the control rate. A convenience for oracles and scripts; environments call :class:`TurningCore`.
    """
    plist = params if isinstance(params, list) else [params]
    rates = {q.sim.control_hz for q in plist}
    if len(rates) != 1:
        raise ValueError(f"all parameter sets must share sim.control_hz, got {sorted(rates)}")
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be finite and > 0, got {duration!r}")
    n_steps = max(1, round(duration * plist[0].sim.control_hz))
    n = len(plist)
    core = TurningCore(n, plist)
    for e in range(n):
        core.reset(e, start, perturbation)
    volts = np.zeros((n_steps, n))
    if u is not None:
        ua = np.asarray(u, dtype=float)
        volts[:] = ua[:n_steps, None] if ua.ndim == 1 else ua[:n_steps]
        if not np.all(np.isfinite(volts)):
            raise ValueError("u must be finite")
    out = np.empty((n_steps, n, core.out.shape[1]))
    for j in range(n_steps):
        out[j] = core.step(volts[j])
    return out
