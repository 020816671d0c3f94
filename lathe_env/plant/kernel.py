r"""The numba kernel: one control step of every env, for any :class:`~lathe_env.plant.rules.Plant`.

It knows the process (the regenerative cut) and the rule kinds of :mod:`lathe_env.plant.rules`, not the plant:
the maps, probes and limits come as arrays from :class:`lathe_env.plant.core.TurningCore`, all in one
:class:`KernelArrays` with the state and the output, and the number of states as the length of its tuple
``dims`` (``(0,) * n_states``), which numba takes as a compile-time constant, so the loops over the states
unroll and vectorise for each plant's size (a run-time ``n`` costs 35 % on the 12 x 12 map, measured).

Per sub-step ``h`` of each env (:mod:`lathe_env.plant.maps` derives the maps):

1. the delayed surface ``s(t - tau)`` at the end and the middle of the sub-step, cubic Lagrange interpolation
   of four stored sub-steps (weights precomputed per env: ``tau`` is generally not a whole number of sub-steps);
   on a plant with nonlinear stages (:class:`~lathe_env.plant.rules.ValveInput`,
   :class:`~lathe_env.plant.rules.EndStop`), then the spool command from the coil current's sub-step mean
   (null bias, play, dead band; held over the sub-step) and the contact block from the stroke (free or on a stop);
2. the in-cut trial ``y = Phi_c x + g_uc u + g_w0 w_0 + g_wm w_m + g_w1 w_1`` with ``w = k_c (a0 + s(t - tau))``;
   with the cutting process of rig version 2 (``proc``, :mod:`lathe_env.plant.process`) each ``w`` also carries
   the force beyond the tangent map, ``(1 + eps) F_K(h_0) - k_c h_0``, the force noise ``eps`` advanced by one
   normal number of the env's stream (:mod:`lathe_env.plant.normals`) and the chip ``h_0`` of the sub-step's
   start, and the cut's force at the end is the Kienzle law's ``(1 + eps) F_K(h)``;
3. the contact: the chip ``a0 - d + s(t - tau)`` at the end of the trial; where it is not positive, the step is
   redone on the passive map with the force ramping to zero, ``y = Phi x + g_u u + (g_0 - g_1) F``;
4. the plant's limits (:class:`~lathe_env.plant.rules.Clamp`, in order);
5. the surface left behind, ``s = min(d, s(t - tau) + a0)`` (the cut one, or out of cut the old one a feed
   deeper in the next pass), into the ring buffer.

At the end of the control step it writes, per env, the columns of ``out`` (:data:`BASE_COLUMNS`, then one per
probe of the plant, then one flag per limit). Layout: env-first (``x[env, state]``, ``PhiT[env, map, col,
row]``): an env's maps stay in the L1 cache over its sub-steps and the row loop of the map runs in SIMD lanes.
Layouts with the envs in the SIMD lanes (env-last, or blocks of 8 envs) were measured 1.4-2.3 x slower on the
map with numba 0.68 on this project's AVX-512 machine, so they are not used.
"""

from __future__ import annotations

import contextlib
import math
from collections import namedtuple
from collections.abc import Iterator
from typing import Any, NamedTuple

import numba
import numba.core.config
import numpy as np
from numpy.typing import NDArray

from lathe_env.plant.normals import normal_step

__all__ = [
    "BASE_COLUMNS",
    "EXT_ROWS",
    "MAP_ROWS",
    "PROC_STATE",
    "KernelArrays",
    "compile_kernel",
    "delay_commands",
    "delayed_all",
    "delayed_one",
    "step_parallel",
    "step_serial",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_MapRows = namedtuple("_MapRows", "gu g01 guc gw0 gwm gw1")
#: Rows of the input-map array ``G[env, row, state]``: out of cut ``g_u`` and ``g_0 - g_1``; in cut ``g_uc`` and
#: the weights of ``w_0``, ``w_m``, ``w_1`` (the quadratic hold of the delayed input).
MAP_ROWS = _MapRows(0, 1, 2, 3, 4, 5)
N_MAP_ROWS = len(MAP_ROWS)
_ExtRows = namedtuple("_ExtRows", "gu g01 guc gw0 gwm gw1 gcmd gcmd_c")
#: Plants with nonlinear stages (a valve input stage, end stops) have two blocks of input rows, free of the stops
#: and in contact, each these rows: the six above (of which ``gu`` and ``guc`` go unused: the kernel adds the
#: voltage's step to the coil current alone, see ``v_gu`` in :data:`lathe_env.plant.maps.KERNEL_SCALARS`), then the
#: held spool command out of cut and in cut. Block ``b`` starts at row ``b * N_EXT_ROWS``; its maps are
#: ``PhiT[env, 2 b]`` (out of cut) and ``PhiT[env, 2 b + 1]`` (in cut). (The stop's preload needs no row: see
#: :func:`_step_env`.)
EXT_ROWS = _ExtRows(*range(8))
N_EXT_ROWS = len(EXT_ROWS)
#: Indices into the kernel's ``ext_idx`` argument: the valve's source state, the stop's two states.
EXT_SOURCE, EXT_STOP_A, EXT_STOP_B = 0, 1, 2

_BaseColumns = namedtuple("_BaseColumns", "d F_mp msv in_cut cut_fraction max_abs_v s")
#: The first columns of the per-control-step output, the same for every plant; the plant's probes and limit
#: flags follow (:class:`lathe_env.plant.core.TurningCore` names them all).
BASE_COLUMNS = _BaseColumns(0, 1, 2, 3, 4, 5, 6)
N_BASE_COLUMNS = len(BASE_COLUMNS)


class KernelArrays(NamedTuple):
    """Everything the kernel reads or writes but the voltages: one argument (numba takes a namedtuple of arrays
    and tuples as one value, typed field by field), built by :class:`~lathe_env.plant.core.TurningCore`, which
    also exposes every field as its attribute of the same name. A new state or input of the kernel is one new
    field here, read in :func:`_step_env`.

    Per-env arrays have ``n_envs`` rows (``n`` below) and are C-contiguous (:func:`compile_kernel` compiles for
    exactly these types); the kernel updates the state fields in place.
    """

    #: ``(0,) * n_states``: its length is the state count, a compile-time constant (module docstring)
    dims: tuple[int, ...]
    #: ``(0,) * n_core``: the states that the trailing (sensor filter) states do not drive
    core_dims: tuple[int, ...]
    #: ``(0,)`` for a plant with nonlinear stages (a valve input stage, end stops), ``()`` without
    ext: tuple[int, ...]
    #: ``(0,)`` for the cutting process of rig version 2 (:mod:`lathe_env.plant.process`), ``()`` for the linear,
    #: deterministic cut, which then compiles to the code it ran before the process existed (a run-time flag cost
    #: v1 4-10 %, measured)
    proc: tuple[int, ...]
    x: FloatArray  #: (n, n_states) state [SI units of each state]
    F: FloatArray  #: (n,) cutting force at the current time [N]
    w_in: FloatArray  #: (n,) the in-cut input ``k_c (a0 + s(t - tau))`` now [N]
    buf: FloatArray  #: (n, L) ring buffer of the surface ``s`` at past sub-steps [m]
    k: IntArray  #: (n,) the ring-buffer index (sub-step) of the current time, in [0, L)
    t: FloatArray  #: (n,) time since reset [s]
    play: FloatArray  #: (n,) the valve's play state: the spool command before the dead band [fraction of rated]
    u: FloatArray  #: (n,) the voltage applied in the last step: the command clipped to ``+-u_max`` [V]
    out: FloatArray  #: (n, n_columns) the last step's output (module docstring)
    #: (n, 3) the process's state now (:data:`PROC_STATE`): the force's random variation [1], the chip thickness
    #: [m] (negative out of the cut), the noise-free force of that chip ``F_K(max(h, 0))`` [N]
    proc_state: FloatArray
    #: (n,) the state of each env's stream of normal numbers, the force noise's (:mod:`lathe_env.plant.normals`)
    rng: NDArray[np.uint64]
    # the fields above the kernel writes (the process's two unread on the linear cut), those below it only reads
    #: (n, n_maps, n_states, n_pad) the sub-step maps, transposed, rows padded to a multiple of 4 with zeros:
    #: out of cut and in cut (``2 b``, ``2 b + 1`` for contact block ``b`` of a plant with nonlinear stages)
    PhiT: FloatArray
    G: FloatArray  #: (n, n_rows, n_pad) input maps (:data:`MAP_ROWS`, or blocks of :data:`EXT_ROWS`) [state/input]
    probe_C: FloatArray  #: (n, n_probes, n_states) output rows of the plant's probes [probe/state]
    probe_D: FloatArray  #: (n, n_probes) their feedthrough from the cutting force [probe/N]
    lim_state: IntArray  #: (n_limits,) the state each clamp bounds, in order
    lim_rate: IntArray  #: (n_limits,) the bounded state's rate, zeroed into the stop (-1: none)
    lim_lo: FloatArray  #: (n, n_limits) lower bounds [unit of the state]
    lim_hi: FloatArray  #: (n, n_limits) upper bounds [unit of the state]
    d_states: IntArray  #: (2,) the states whose difference is the relative displacement d [m]
    ext_idx: IntArray  #: (3,) the valve's source state, the end stop's two states (:data:`EXT_SOURCE`, ...)
    pars: NDArray[np.void]  #: (n,) records of :data:`lathe_env.plant.maps.KERNEL_SCALARS`


_ProcState = namedtuple("_ProcState", "eps h fk")
#: The columns of :attr:`KernelArrays.proc_state` (one array, not three: the compiled entry point unboxes every
#: array of every call, 60 ns each, a tenth of a single env's step for these, measured)
PROC_STATE = _ProcState(0, 1, 2)

#: The leading fields of :class:`KernelArrays` that are tuples of sizes rather than arrays (:func:`step_parallel`)
N_SIZE_FIELDS = 4


@numba.njit(cache=True, inline="always")
def _interp(buf: FloatArray, e: int, j: int, n: int, w: FloatArray) -> float:
    """``s`` at ``n`` sub-steps (plus the fraction in the weights ``w``) before sub-step ``j`` of env ``e``.

    The nodes are ``m - 1 .. m + 2`` with ``m = j - n - 1``; the newest, ``j - n + 1``, is in the past because
    the delay spans at least two sub-steps (``n >= 2``, checked by :class:`TurningParams`). Cubic rather than
    linear so that the delay term is not what limits the accuracy: its error is O(h^4) against the O(h^2) of
    the force hold.
    """
    L = buf.shape[1]
    # node m - 1; the buffer holds at least n + 4 sub-steps, so one wrap by a comparison is enough (an integer
    # modulo here cost about 10 % of the whole sub-step)
    i0 = j - n - 2
    if i0 < 0:
        i0 += L
    i1 = i0 + 1 if i0 + 1 < L else 0
    i2 = i1 + 1 if i1 + 1 < L else 0
    i3 = i2 + 1 if i2 + 1 < L else 0
    return w[0] * buf[e, i0] + w[1] * buf[e, i1] + w[2] * buf[e, i2] + w[3] * buf[e, i3]


@numba.njit(cache=True)
def delayed_one(buf: FloatArray, k: IntArray, pars: NDArray[np.void], e: int) -> float:
    """``s(t - tau)`` [m] of env ``e`` at its current time."""
    return _interp(buf, e, k[e], pars[e].delay_n, pars[e].delay_w)


@numba.njit(cache=True)
def delayed_all(buf: FloatArray, k: IntArray, pars: NDArray[np.void], res: FloatArray) -> None:
    """``res[e] = s(t - tau)`` of every env at its current time."""
    for e in range(res.shape[0]):
        res[e] = _interp(buf, e, k[e], pars[e].delay_n, pars[e].delay_w)


@numba.njit(cache=True)
def delay_commands(u: FloatArray, pending: FloatArray, lag: IntArray, now: FloatArray) -> None:
    """The controller's latency: ``now[e]`` is env ``e``'s command of ``lag[e]`` control steps ago (``u[e]`` itself
    when ``lag[e] = 0``); ``pending[e, :lag[e]]`` holds its commands not yet applied, oldest first, and takes
    ``u[e]`` at its end."""
    for e in range(u.shape[0]):
        L = lag[e]
        if L == 0:
            now[e] = u[e]
            continue
        now[e] = pending[e, 0]
        for j in range(L - 1):
            pending[e, j] = pending[e, j + 1]
        pending[e, L - 1] = u[e]


@numba.njit(cache=True, inline="always")
def _apply_map(
    PhiT: FloatArray, G: FloatArray, e: int, m: int, x: FloatArray, y: FloatArray, n: int, nc: int,
    r0w: int, w0: float, r1w: int, w1: float, r2w: int, w2: float, r3w: int, w3: float,
) -> None:  # fmt: skip
    """``y = G[r0w] w0 + G[r1w] w1 + G[r2w] w2 + G[r3w] w3 + Phi_m x_e`` of env ``e`` (``PhiT`` holds the maps
    transposed, ``G`` the input maps), four rows at a time in registers; every ``y[r]`` adds its terms in the
    order of the plain loop (the inputs, then ``c = 0, 1, ...``), so the result is that loop's, bit for bit.

    The rows of the first ``nc`` states read only those states (the trailing ones, sensor filters, drive none of
    them: their block of the map is zero, checked where the maps are made); the trailing rows read all ``n``
    (``nc = n`` for a plant without such states)."""
    nb = nc - nc % 4
    for r0 in range(0, nb, 4):
        a0 = G[e, r0w, r0] * w0 + G[e, r1w, r0] * w1 + G[e, r2w, r0] * w2 + G[e, r3w, r0] * w3
        a1 = G[e, r0w, r0 + 1] * w0 + G[e, r1w, r0 + 1] * w1 + G[e, r2w, r0 + 1] * w2 + G[e, r3w, r0 + 1] * w3
        a2 = G[e, r0w, r0 + 2] * w0 + G[e, r1w, r0 + 2] * w1 + G[e, r2w, r0 + 2] * w2 + G[e, r3w, r0 + 2] * w3
        a3 = G[e, r0w, r0 + 3] * w0 + G[e, r1w, r0 + 3] * w1 + G[e, r2w, r0 + 3] * w2 + G[e, r3w, r0 + 3] * w3
        for c in range(nc):
            xc = x[e, c]
            a0 += PhiT[e, m, c, r0] * xc
            a1 += PhiT[e, m, c, r0 + 1] * xc
            a2 += PhiT[e, m, c, r0 + 2] * xc
            a3 += PhiT[e, m, c, r0 + 3] * xc
        y[r0] = a0
        y[r0 + 1] = a1
        y[r0 + 2] = a2
        y[r0 + 3] = a3
    for r in range(nb, n):
        a = G[e, r0w, r] * w0 + G[e, r1w, r] * w1 + G[e, r2w, r] * w2 + G[e, r3w, r] * w3
        nr = nc if r < nc else n
        for c in range(nr):
            a += PhiT[e, m, c, r] * x[e, c]
        y[r] = a


@numba.njit(cache=True, inline="always")
def _apply_map_pairs(
    PhiT: FloatArray, G: FloatArray, e: int, m: int, x: FloatArray, y: FloatArray, n: int, nc: int,
    r0w: int, w0: float, r1w: int, w1: float, r2w: int, w2: float, r3w: int, w3: float,
) -> None:  # fmt: skip
    """:func:`_apply_map` for the maps of plants with nonlinear stages, whose row dimension is padded to a
    multiple of four (zeros) and whose ``nc`` is a multiple of four: all rows in blocks of four, two blocks at a
    time, a block of the trailing (filter) rows reading all ``n`` states, the others the first ``nc``.

    Two blocks at once give the processor two independent chains of multiply-adds to overlap. (Not used for the
    12-state plant: its three blocks ran 1.4 x slower this way than one at a time in :func:`_apply_map`,
    measured; the 14-state one runs faster in pairs.)"""
    n_blocks = -(-n // 4)
    core_blocks = nc // 4
    for b in range(0, n_blocks, 2):
        r0 = 4 * b
        r1 = r0 + 4
        cols0 = nc if b < core_blocks else n
        a0 = G[e, r0w, r0] * w0 + G[e, r1w, r0] * w1 + G[e, r2w, r0] * w2 + G[e, r3w, r0] * w3
        a1 = G[e, r0w, r0 + 1] * w0 + G[e, r1w, r0 + 1] * w1 + G[e, r2w, r0 + 1] * w2 + G[e, r3w, r0 + 1] * w3
        a2 = G[e, r0w, r0 + 2] * w0 + G[e, r1w, r0 + 2] * w1 + G[e, r2w, r0 + 2] * w2 + G[e, r3w, r0 + 2] * w3
        a3 = G[e, r0w, r0 + 3] * w0 + G[e, r1w, r0 + 3] * w1 + G[e, r2w, r0 + 3] * w2 + G[e, r3w, r0 + 3] * w3
        if b + 1 < n_blocks:
            cols1 = nc if b + 1 < core_blocks else n
            c0 = G[e, r0w, r1] * w0 + G[e, r1w, r1] * w1 + G[e, r2w, r1] * w2 + G[e, r3w, r1] * w3
            c1 = G[e, r0w, r1 + 1] * w0 + G[e, r1w, r1 + 1] * w1 + G[e, r2w, r1 + 1] * w2 + G[e, r3w, r1 + 1] * w3
            c2 = G[e, r0w, r1 + 2] * w0 + G[e, r1w, r1 + 2] * w1 + G[e, r2w, r1 + 2] * w2 + G[e, r3w, r1 + 2] * w3
            c3 = G[e, r0w, r1 + 3] * w0 + G[e, r1w, r1 + 3] * w1 + G[e, r2w, r1 + 3] * w2 + G[e, r3w, r1 + 3] * w3
            both = min(cols0, cols1)
            for c in range(both):
                xc = x[e, c]
                a0 += PhiT[e, m, c, r0] * xc
                a1 += PhiT[e, m, c, r0 + 1] * xc
                a2 += PhiT[e, m, c, r0 + 2] * xc
                a3 += PhiT[e, m, c, r0 + 3] * xc
                c0 += PhiT[e, m, c, r1] * xc
                c1 += PhiT[e, m, c, r1 + 1] * xc
                c2 += PhiT[e, m, c, r1 + 2] * xc
                c3 += PhiT[e, m, c, r1 + 3] * xc
            for c in range(both, cols1):
                xc = x[e, c]
                c0 += PhiT[e, m, c, r1] * xc
                c1 += PhiT[e, m, c, r1 + 1] * xc
                c2 += PhiT[e, m, c, r1 + 2] * xc
                c3 += PhiT[e, m, c, r1 + 3] * xc
            y[r1] = c0
            y[r1 + 1] = c1
            y[r1 + 2] = c2
            y[r1 + 3] = c3
        else:
            for c in range(cols0):
                xc = x[e, c]
                a0 += PhiT[e, m, c, r0] * xc
                a1 += PhiT[e, m, c, r0 + 1] * xc
                a2 += PhiT[e, m, c, r0 + 2] * xc
                a3 += PhiT[e, m, c, r0 + 3] * xc
        y[r0] = a0
        y[r0 + 1] = a1
        y[r0 + 2] = a2
        y[r0 + 3] = a3


@numba.njit(cache=True, inline="always")
def _step_env(e: int, a: KernelArrays, u_in: FloatArray, y: FloatArray) -> None:
    """Advance env ``e`` of ``a`` by one control step (``pars[e].nsub`` sub-steps) with the command ``u_in[e]``
    [V] held, clipped to the amplifier's ``+-u_max`` (the voltage applied goes to ``a.u[e]``); ``y`` is scratch
    space of at least ``len(dims)``.

    ``ext`` is ``(0,)`` for a plant with nonlinear stages (its length, like that of ``dims``, is a compile-time
    constant: a linear plant compiles without them and runs the code it ran before they existed): then each
    sub-step first computes the spool command from the valve's input stage (play state ``play[e]``) and picks the
    contact block from the stroke ``x[a] - x[b]`` at the start of the sub-step (:mod:`lathe_env.plant.maps`)."""
    # the fields in locals, as the body used them when they were arguments (extracting a member of the tuple is
    # free: numba passes the tuple's members as separate values)
    x, F, w_in, buf, k, t = a.x, a.F, a.w_in, a.buf, a.k, a.t
    PhiT, G, probe_C, probe_D = a.PhiT, a.G, a.probe_C, a.probe_D
    lim_state, lim_rate, lim_lo, lim_hi = a.lim_state, a.lim_rate, a.lim_lo, a.lim_hi
    d_states, ext_idx, pars, play, u_out, out = a.d_states, a.ext_idx, a.pars, a.play, a.u, a.out
    ps, rng = a.proc_state, a.rng
    n = len(a.dims)  # a compile-time constant (module docstring)
    nc = len(a.core_dims)
    has_ext = len(a.ext) > 0
    has_proc = len(a.proc) > 0
    L = buf.shape[1]
    pe = pars[e]
    kc = pe.kc
    a0 = pe.a0
    dn = pe.delay_n
    dw = pe.delay_w
    mn = pe.mid_n
    mw = pe.mid_w
    deq = pe.d_eq
    nsub = pe.nsub
    dp = d_states[0]
    dm = d_states[1]
    n_probe = probe_C.shape[1]
    n_lim = lim_state.shape[0]
    base = N_BASE_COLUMNS
    for q in range(n_lim + 1):  # the limits' flags and the end stops' contact flag
        out[e, base + n_probe + q] = 0.0
    ue = min(max(u_in[e], -pe.u_max), pe.u_max)  # the amplifier saturates
    u_out[e] = ue
    v_beta_u = pe.v_beta * ue  # the voltage's share of the coil current's sub-step mean (held: the same each one)
    gu_src = pe.v_gu * ue  # ... and of the coil current's step
    msv = 0.0
    maxv = 0.0
    n_cut = 0
    in_stop = 0.0
    blk = 0
    rb = 0
    src = ext_idx[EXT_SOURCE]
    sa = ext_idx[EXT_STOP_A]
    sb = ext_idx[EXT_STOP_B]
    # the nonlinear stages' scalars in locals (read once: loads from the record inside the loop are not hoisted,
    # as the kernel writes other arrays there)
    v_alpha = pe.v_alpha
    v_inv = pe.v_inv_scale
    v_bias = pe.v_bias
    v_hp = pe.v_half_play
    v_th = pe.v_threshold
    st_lim = pe.st_limit
    yp = play[e]
    cmd = 0.0
    shift = 0.0
    Fk = F[e]
    wk = w_in[e]
    d = 0.0
    s = 0.0
    # the cutting process: the force's rest beyond the tangent map at the sub-step's nodes (lathe_env.plant.process)
    kz_b = pe.kz_b
    kz_e = pe.kz_e
    ou_phi = pe.ou_phi
    ou_q = pe.ou_q
    kz_f0 = pe.kz_f0
    inv_a0 = pe.inv_a0
    bc = pe.kz_bc  # the binomial coefficients C(e, 1..7) of the series of (1 + y)^e
    bc1, bc2, bc3, bc4, bc5, bc6, bc7 = bc[0], bc[1], bc[2], bc[3], bc[4], bc[5], bc[6]
    ep = ps[e, PROC_STATE.eps]
    hs = ps[e, PROC_STATE.h]
    fb = ps[e, PROC_STATE.fk]
    rs = rng[e]  # the stream's state in a register over the sub-steps, written back once
    for _ in range(nsub):
        # k is kept as a ring-buffer index in [0, L) (wrapped here, not by a modulo)
        j = k[e] + 1
        if j >= L:
            j = 0
        s_del = _interp(buf, e, j, dn, dw)
        w1 = kc * (a0 + s_del)
        wm = kc * (a0 + _interp(buf, e, j, mn, mw))
        if has_proc:
            # eps at the end of the sub-step (the exact recursion), linear between; the force beyond the tangent,
            # (1 + eps) F_K(h0) - k_c h0, with the chip h0 of the sub-step's start (0 out of the cut)
            z, rs = normal_step(rs)
            e1 = ou_phi * ep + ou_q * z
            em = 0.5 * (ep + e1)
            rest = fb - (kc * hs if hs > 0.0 else 0.0)
            w0x = wk + (rest + ep * fb)
            wmx = wm + (rest + em * fb)
            w1x = w1 + (rest + e1 * fb)
            ep = e1
        else:
            w0x, wmx, w1x = wk, wm, w1
        if has_ext:
            # the valve's input stage: m = mean coil current over the sub-step / rated + null bias; play; dead band
            mi = (v_alpha * x[e, src] + v_beta_u) * v_inv + v_bias
            yp = min(max(yp, mi - v_hp), mi + v_hp)
            cmd = yp - v_th if yp > v_th else (yp + v_th if yp < -v_th else 0.0)
            # the end stops: the contact block from the stroke at the start of the sub-step
            # On a stop the contact force is -k (s -+ limit) - h s': the contact map (-k s - h s') applied to the
            # state with x[a] moved by -+limit, then moved back. Exact, because nothing but the contact depends on
            # x[a] itself (the eliminator has no spring to ground: its column of the free map is zero, checked
            # where the maps are made), and it needs no preload input.
            stroke = x[e, sa] - x[e, sb]
            blk = 0
            shift = 0.0
            if stroke > st_lim:
                blk, shift = 1, st_lim
            elif stroke < -st_lim:
                blk, shift = 1, -st_lim
            if blk:
                in_stop = 1.0
                x[e, sa] -= shift
            # in-cut trial. The voltage drives the coil alone (checked where the maps are made), so it is added to
            # that state after the map instead of as a row of it: four inputs, as the linear plant has. (One call
            # for both contact blocks: a branch between two inlined maps ran the sub-step 1.7 x slower, measured.)
            rb = blk * N_EXT_ROWS
            _apply_map_pairs(
                PhiT, G, e, 2 * blk + 1, x, y, n, nc, rb + EXT_ROWS.gcmd_c, cmd, rb + EXT_ROWS.gw0, w0x,
                rb + EXT_ROWS.gwm, wmx, rb + EXT_ROWS.gw1, w1x,
            )  # fmt: skip
            y[src] += gu_src
            y[sa] += shift
        else:
            # in-cut trial: exact map with the cutting stiffness inside, w quadratic across the sub-step
            _apply_map(
                PhiT, G, e, 1, x, y, n, nc, MAP_ROWS.guc, ue, MAP_ROWS.gw0, w0x, MAP_ROWS.gwm, wmx, MAP_ROWS.gw1, w1x
            )
        chip = a0 - (y[dp] - y[dm]) + s_del
        in_cut = chip > 0.0 and kc > 0.0
        if in_cut:
            if has_proc:
                if kz_e == 1.0:
                    fb = kz_b * chip
                else:
                    # F_K(h) = F_K(a0) (1 + y)^e, y = h / a0 - 1: within 5 % of the nominal chip (every stable
                    # cut) its binomial series to y^7 (relative error below 1e-12), beyond it (chatter)
                    # exp(e log h), 20 % cheaper than the power function (measured); the power was a fifth of the
                    # sub-step's time
                    yk = chip * inv_a0 - 1.0
                    if -0.05 < yk < 0.05:
                        fb = kz_f0 * (
                            1.0 + yk * (bc1 + yk * (bc2 + yk * (bc3 + yk * (bc4 + yk * (bc5 + yk * (bc6 + yk * bc7))))))
                        )
                    else:
                        fb = kz_b * math.exp(kz_e * math.log(chip))
                Fn = (1.0 + ep) * fb
            else:
                Fn = kc * chip
            n_cut += 1
        else:
            # the tool left the cut within the sub-step: the force ramps down to 0 on the passive map
            Fn = 0.0
            # (unused slots carry zero weights, which add exactly nothing)
            if has_ext:
                rb = blk * N_EXT_ROWS
                _apply_map(
                    PhiT, G, e, 2 * blk, x, y, n, nc, rb + EXT_ROWS.g01, Fk, rb + EXT_ROWS.gcmd, cmd,
                    rb + EXT_ROWS.g01, 0.0, rb + EXT_ROWS.g01, 0.0,
                )  # fmt: skip
                y[src] += gu_src
                y[sa] += shift
            else:
                _apply_map(
                    PhiT, G, e, 0, x, y, n, nc, MAP_ROWS.gu, ue, MAP_ROWS.g01, Fk, MAP_ROWS.g01, 0.0, MAP_ROWS.g01, 0.0
                )
        for r in range(n):
            x[e, r] = y[r]
        wk = w1
        # the plant's hard limits, in order
        for q in range(n_lim):
            st = lim_state[q]
            rt = lim_rate[q]
            if x[e, st] > lim_hi[e, q]:
                x[e, st] = lim_hi[e, q]
                if rt >= 0 and x[e, rt] > 0.0:
                    x[e, rt] = 0.0
                out[e, base + n_probe + q] = 1.0
            elif x[e, st] < lim_lo[e, q]:
                x[e, st] = lim_lo[e, q]
                if rt >= 0 and x[e, rt] < 0.0:
                    x[e, rt] = 0.0
                out[e, base + n_probe + q] = 1.0
        d = x[e, dp] - x[e, dm]
        if has_proc:
            hs = a0 - d + s_del
            if not in_cut:
                fb = 0.0
        # surface left behind: the cut one, or (out of cut) the old one a feed deeper in the next pass
        s = min(d, s_del + a0)
        buf[e, j] = s
        k[e] = j
        Fk = Fn
        v = d - deq
        msv += v * v
        if abs(v) > maxv:
            maxv = abs(v)
    F[e] = Fk
    w_in[e] = wk
    if has_ext:
        play[e] = yp
    if has_proc:
        ps[e, PROC_STATE.eps] = ep
        ps[e, PROC_STATE.h] = hs
        ps[e, PROC_STATE.fk] = fb
        rng[e] = rs
    t[e] += nsub * pe.dt
    out[e, BASE_COLUMNS.d] = d
    out[e, BASE_COLUMNS.F_mp] = Fk
    out[e, BASE_COLUMNS.msv] = msv / nsub
    out[e, BASE_COLUMNS.in_cut] = 1.0 if Fk > 0.0 else 0.0
    out[e, BASE_COLUMNS.cut_fraction] = n_cut / nsub
    out[e, BASE_COLUMNS.max_abs_v] = maxv
    out[e, BASE_COLUMNS.s] = s
    out[e, base + n_probe + n_lim] = in_stop
    for q in range(n_probe):
        val = Fk * probe_D[e, q]
        for c in range(n):
            val += probe_C[e, q, c] * x[e, c]
        out[e, base + q] = val


#: :func:`_step_env` compiled as a function of its own for the threaded kernel: inlined into its parallel loop,
#: some of its writes after the sub-step loop were lost (the cutting process's state, measured with numba 0.68)
_step_env_call = numba.njit(cache=True, inline="never")(_step_env.py_func)


@numba.njit(cache=True)
def step_serial(a: KernelArrays, u_in: FloatArray) -> None:
    """Advance every env of ``a`` by one control step with the commanded voltages ``u_in`` (n,) [V], one env
    after the other (the fastest for a few envs)."""
    y = np.zeros(a.PhiT.shape[3])  # the padded row count (maps of plants with nonlinear stages are applied padded)
    for e in range(a.x.shape[0]):
        _step_env(e, a, u_in, y)


@numba.njit(cache=True, parallel=True)
def step_parallel(a: KernelArrays, u_in: FloatArray) -> None:
    """:func:`step_serial` with the envs spread over numba's threads (for large batches; the envs are
    independent, so the result is the same bit for bit)."""
    # numba's parallel loop takes a tuple in as its members, one level deep: the tuples of sizes inside ``a``
    # would be a second level, which it rejects. So the sizes go in as tuples of their own and the rest of ``a``
    # as one tuple of arrays, nothing of ``a`` itself is read in the loop, and ``a`` is put together again
    # inside it (free: the same values)
    dims, core_dims, ext, proc, arrays = a.dims, a.core_dims, a.ext, a.proc, a[N_SIZE_FIELDS:]
    n_envs, n_pad = a.x.shape[0], a.PhiT.shape[3]
    for e in numba.prange(n_envs):
        y = np.zeros(n_pad)
        # (mypy cannot type a slice of a namedtuple field by field; the fields are in order, by construction)
        _step_env_call(e, KernelArrays(dims, core_dims, ext, proc, *arrays), u_in, y)  # type: ignore[arg-type]


@contextlib.contextmanager
def _slp_vectorizer() -> Iterator[None]:
    """LLVM's superword-level-parallelism vectoriser on for the compilations inside (numba leaves it off by
    default, and reads the setting at each compilation). It packs the four row accumulators of
    :func:`_apply_map` into one vector register: the same IEEE operations per row, so the same numbers."""
    config: Any = numba.core.config  # its settings are made at run time, so mypy does not see them
    old = config.SLP_VECTORIZE
    config.SLP_VECTORIZE = 1
    try:
        yield
    finally:
        config.SLP_VECTORIZE = old


def compile_kernel(kernel: Any, args: tuple[Any, ...]) -> Any:
    """Compile ``kernel`` (:func:`step_serial` or :func:`step_parallel`) for the types of ``args``, with the SLP
    vectoriser (or load it from numba's cache, where it was compiled so): the 12 x 12 map runs 2.1 x faster
    (measured, bit for bit the same result). :class:`~lathe_env.plant.core.TurningCore` calls it before a
    kernel's first step.

    ``args`` is ``(arrays, u_in)``: a :class:`KernelArrays` and the commanded voltages. Returns the compiled
    function for exactly these types: numba's entry point of that signature, which skips the dispatcher's type
    resolution of every array on every call (0.65 us a call for the 21 arrays, measured: a quarter of a single
    env's physics step). A caller must pass arguments of these types only (C-contiguous arrays of the same dtypes
    and dimensions, tuples of the same lengths)."""
    sig = tuple(numba.typeof(a) for a in args)
    with _slp_vectorizer():
        kernel.compile(sig)
    compiled = kernel.overloads.get(sig)
    return compiled.entry_point if compiled is not None else kernel
