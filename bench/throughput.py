"""Throughput and accuracy of ``lathe_env``, every figure beside a reference measured in the same run.

Run with ``.venv/bin/python bench/throughput.py [--quick] [--skip-jitcdde] [--skip-sb3] [--out PATH]``. One run
prints one markdown table (measurement | ours | reference | ratio | target | status) and writes it, with its
header lines, to ``--out`` (default ``results/throughput.md``; written to a temporary file and renamed, so a
reader never sees half a table).

The machines this runs on are shared and their speed varies from run to run (and within a run), so an absolute
figure says little on its own: the figures to trust are the *ratios* against a reference measured in the same
process, interleaved with the measurement of interest. Every timed figure is therefore the median of ``R``
repeats taken in alternating order (ours first, then the reference first, ...), after warm-ups (numba compiles or
loads its kernels on first use, and the first passes of any Python loop are slower). Absolute targets are printed
and checked too, for information.

Rows:

1. **Single env** steps/s of ``gym.make("lathe_env/Turning-v0")`` against ``gym.make("CartPole-v1")`` (both with
   the default wrappers a user gets), stepped with a constant action and reset inside the timed loop whenever an
   episode ends, as in a training loop. Also the reset time of ``TurningRandom-v0`` (a new machine and cutting
   condition per reset: a matrix exponential and an analytic stability limit) against ``Turning-v0``'s.
2. **Vector env** env-steps/s of the native :class:`lathe_env.vector_env.TurningVectorEnv`
   (``gym.make_vec(..., vectorization_mode="vector_entry_point")``, autoreset ``NEXT_STEP``, constant zero action)
   at N = 1, 16, 256, 1024 against CartPole's native vector env at the same N; simulated lathe seconds per wall
   second (env-steps/s x the control period); and the peak memory per env (:mod:`tracemalloc` around creation,
   reset and a few steps of the N-env vector env, peak / N; numpy registers its buffers with tracemalloc) against
   CartPole's vector env. From ``lathe_env.dynamics.PARALLEL_MIN_ENVS`` envs on, the core times its serial and
   its threaded kernel as it runs and steps with the faster (a thread pool spin-waiting on busy cores can be far
   slower than one thread); a diagnostic row at N = 256 sets numba to one thread against that default.
3. **jitcdde**, the same model written independently (``bench/jitcdde_model.py``), on the same second of cutting
   (steady start, workpiece displaced 1 um, passive holder), integration only (compilation timed apart). Its
   tolerance ladder (``rtol = atol``) is walked loosest first: (a) the loosest tolerance whose error is no worse
   than ours (the comparison at equal accuracy, as ``jitcdde_model.compare`` makes it) and (b) the loosest whose
   error is <= 1e-3 (the most favourable to jitcdde that the target allows). Ours: a ``TurningCore(1, p)`` stepped
   over the same second, construction excluded (single trajectory), and a ``TurningCore(1024, p)`` stepped the
   same way (batched; lathe seconds of all 1024 envs per wall second). Errors: relative L2 of ``d - d_eq`` at the
   control instants against our core with 8x the sub-steps. The target (>= 100x jitcdde) is checked against both
   (a) and (b), for the single trajectory and the batch, on separate rows: a single trajectory is not expected to
   reach it; the batch is.
4. **SB3 PPO** training timesteps/s (``MlpPolicy``, default net [64, 64], 8 envs, ``n_steps=256``,
   ``batch_size=256``, otherwise SB3's defaults, CPU, seed 0), timesteps / wall time of ``model.learn`` after a
   warm-up ``learn`` of one rollout, on Turning-v0 through ``lathe_env.sb3.make_sb3_vec_env`` (our adapter under
   ``VecMonitor``), on Turning-v0 through SB3's ``make_vec_env`` (``DummyVecEnv`` of single envs), and on
   ``Pendulum-v1`` through ``make_vec_env``. torch runs on one thread for all three (``torch.set_num_threads(1)``)
   so that the networks cost the same and do not compete with numba for the two cores. Target: adapter /
   Pendulum >= 0.9 (the environment is not the bottleneck of training).
5. **Accuracy** beside the speed: relative L2 error of ``d - d_eq`` over 0.5 s at the default condition, from the
   ``"steady"`` start (+1 um) and from the ``"entry"`` start, against the same run with 8x the sub-steps; the
   reference column is the error of a run with 2x the sub-steps against the same reference, so the ratio is the
   convergence factor of halving the sub-step (about 8 for a third-order method).
"""

from __future__ import annotations

import os

# Single-threaded BLAS, set before numpy is imported (OpenBLAS, OpenMP and MKL read these once, when they load).
# Building an env computes matrix exponentials of 12x12 matrices; on a shared, loaded machine a multi-threaded
# BLAS fighting for busy cores over such small matrices made that setup about 30x slower (0.4 ms -> 14 ms per
# simulate() call), a cost that belongs to the machine, not to the code measured. Numba's own thread pool is
# not affected (it keeps numba.get_num_threads() threads, printed in the header).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import functools  # noqa: E402
import importlib.metadata  # noqa: E402
import importlib.util  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from types import ModuleType  # noqa: E402
from typing import Any  # noqa: E402

import gymnasium as gym  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

import lathe_env  # noqa: E402  (registers lathe_env/Turning-v0 and lathe_env/TurningRandom-v0)
from lathe_env.atomic import atomic_write  # noqa: E402
from lathe_env.dynamics import (  # noqa: E402
    OUT,
    PARALLEL_MIN_ENVS,
    StartMode,
    TurningCore,
    discretise,
    simulate,
    static_equilibrium,
)
from lathe_env.params import TurningParams  # noqa: E402

FloatArray = NDArray[np.float64]

#: Absolute target for the single Turning-v0 env [steps/s].
TARGET_RATE = 50_000.0
#: Target for the ratio Turning-v0 / CartPole-v1 of single-env step rates.
TARGET_RATIO = 0.3
#: Number of envs at which the vector targets apply.
VEC_TARGET_N = 256
#: Absolute target for the vector env at :data:`VEC_TARGET_N` envs [env-steps/s].
TARGET_VEC_RATE = 1_500_000.0
#: Target for the ratio of vector env-steps/s, Turning / CartPole, at :data:`VEC_TARGET_N` envs.
TARGET_VEC_RATIO = 0.3
#: Numbers of envs of the vector rows.
VEC_SIZES = (1, 16, 256, 1024)
#: Target for simulated seconds per wall second, ours / jitcdde, at an error no worse than :data:`TARGET_ERROR`.
TARGET_JITCDDE_RATIO = 100.0
#: Largest relative L2 error allowed beside a speed figure.
TARGET_ERROR = 1e-3
#: Target for PPO timesteps/s, Turning-v0 through the adapter / Pendulum-v1.
TARGET_SB3_RATIO = 0.9
#: Sub-step counts tried, coarsest first, for our run at the accuracy the target allows (error <= 1e-3).
COARSE_SUBSTEPS = (2, 3, 4, 5)
#: Envs of the batched jitcdde comparison.
BATCH_ENVS = 1024
#: PPO settings of row 4.
SB3_ENVS = 8
SB3_N_STEPS = 256
SB3_BATCH_SIZE = 256
#: Perturbation of x_w at t = 0 [m] of the accuracy rows (as in ``bench/jitcdde_model.py``).
PERTURBATION = 1e-6


# ---------------------------------------------------------------------------------------------------- helpers
def steps_per_second(env: gym.Env[Any, Any], action: Any, n_steps: int) -> float:
    """Step ``env`` ``n_steps`` times with the constant ``action``; return the rate [steps/s].

    The env is reset whenever an episode ends (inside the timed loop); it must have been reset before. Time
    is measured with :func:`time.perf_counter`.
    """
    step = env.step
    reset = env.reset
    t0 = time.perf_counter()
    for _ in range(n_steps):
        _, _, terminated, truncated, _ = step(action)
        if terminated or truncated:
            reset()
    elapsed = time.perf_counter() - t0
    return n_steps / elapsed


def vector_steps_per_second(env: gym.vector.VectorEnv[Any, Any, Any], action: Any, n_steps: int) -> float:
    """Step the vector ``env`` ``n_steps`` times with the constant batched ``action``; return env-steps/s.

    The env must have been reset; sub-envs that end are reset by the env itself (its autoreset), inside the
    timed loop.
    """
    step = env.step
    t0 = time.perf_counter()
    for _ in range(n_steps):
        step(action)
    elapsed = time.perf_counter() - t0
    return n_steps * env.num_envs / elapsed


def reset_time_ms(env: gym.Env[Any, Any], n_resets: int) -> float:
    """Median wall time of one ``env.reset()`` [ms] over ``n_resets`` resets (after one warm-up reset)."""
    env.reset(seed=0)
    times = []
    for _ in range(n_resets):
        t0 = time.perf_counter()
        env.reset()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def interleaved(measures: Sequence[Callable[[], float]], repeats: int) -> list[list[float]]:
    """Call each of ``measures`` ``repeats`` times in alternating order (as listed in even repeats, reversed in
    odd ones), so that a drift of the machine's speed falls on all of them alike; the results, per measure."""
    results: list[list[float]] = [[] for _ in measures]
    for r in range(repeats):
        order = range(len(measures)) if r % 2 == 0 else range(len(measures) - 1, -1, -1)
        for i in order:
            results[i].append(measures[i]())
    return results


def medians(measures: Sequence[Callable[[], float]], repeats: int) -> list[float]:
    """Medians of :func:`interleaved`."""
    return [statistics.median(r) for r in interleaved(measures, repeats)]


def peak_kb_per_env(make: Callable[[], gym.vector.VectorEnv[Any, Any, Any]], action: Any, n_steps: int) -> float:
    """Peak traced memory [kB] of creating, resetting and stepping ``n_steps`` times the vector env ``make()``,
    divided by its number of envs (:mod:`tracemalloc`; numpy reports its buffers to it)."""
    tracemalloc.start()
    try:
        env = make()
        env.reset(seed=0)
        for _ in range(n_steps):
            env.step(action)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    n = env.num_envs
    env.close()
    return peak / n / 1e3


def rel_l2(a: FloatArray, ref: FloatArray) -> float:
    """Relative L2 error ``||a - ref|| / ||ref||``."""
    return float(np.linalg.norm(a - ref) / np.linalg.norm(ref))


def deviation(p: TurningParams, duration: float, start: StartMode = "steady") -> FloatArray:
    """``d - d_eq`` [m] at the end of each control step of :func:`simulate` (passive, one env)."""
    out = simulate(p, duration, start=start, perturbation=PERTURBATION)
    return np.asarray(out[:, 0, OUT.D] - static_equilibrium(p)[1])


def finer(p: TurningParams, factor: int) -> TurningParams:
    """``p`` with ``factor`` times the sub-steps per control step."""
    return p.replace(sim=p.sim.replace(substeps=factor * p.sim.substeps))


def core_run(p: TurningParams, n_envs: int, duration: float) -> tuple[FloatArray, float]:
    """Step a ``TurningCore(n_envs, p)`` (steady start, +:data:`PERTURBATION`) over ``duration`` seconds, passive.

    Returns ``d - d_eq`` [m] at the end of each control step, shape (n_steps, n_envs), and the wall time of the
    stepping alone [s] (construction and reset excluded; copying ``d`` out of each step included).
    """
    core = TurningCore(n_envs, p)
    for e in range(n_envs):
        core.reset(e, "steady", PERTURBATION)
    n_steps = max(1, round(duration * p.sim.control_hz))
    u = np.zeros(n_envs)
    d = np.empty((n_steps, n_envs))
    step = core.step
    t0 = time.perf_counter()
    for j in range(n_steps):
        d[j] = step(u)[:, OUT.D]
    wall = time.perf_counter() - t0
    return d - static_equilibrium(p)[1], wall


def _timed(fn: Callable[[], object]) -> float:
    """Wall time of one call of ``fn`` [s]."""
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def one_thread(fn: Callable[..., float], *args: Any) -> float:
    """``fn(*args)`` with numba's parallel kernels on one thread (the thread count restored after)."""
    n = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        return fn(*args)
    finally:
        numba.set_num_threads(n)


def pass_miss(ok: bool) -> str:
    """``"PASS"`` or ``"MISS"``."""
    return "PASS" if ok else "MISS"


def version(dist: str) -> str:
    """Installed version of the distribution ``dist``, or ``"-"``."""
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "-"


def load_jitcdde_model() -> ModuleType | None:
    """``bench/jitcdde_model.py`` as a module, or None if jitcdde is not importable (loaded by path, so this
    works whether the script is run directly or imported from the tests)."""
    if importlib.util.find_spec("jitcdde") is None:
        return None
    cached = sys.modules.get("jitcdde_model")
    if cached is not None:
        return cached
    spec = importlib.util.spec_from_file_location("jitcdde_model", Path(__file__).with_name("jitcdde_model.py"))
    if spec is None or spec.loader is None:
        return None
    module = importlib.util.module_from_spec(spec)
    sys.modules["jitcdde_model"] = module
    spec.loader.exec_module(module)
    return module


# ------------------------------------------------------------------------------------------------------ table
@dataclass(frozen=True)
class Row:
    """One line of the table (all cells already formatted)."""

    measurement: str
    ours: str
    reference: str = "-"
    ratio: str = "-"
    target: str = "-"
    status: str = "info"


def fmt_rate(x: float) -> str:
    """A rate with thousands separators (3 significant digits below 100)."""
    return f"{x:,.0f}" if x >= 100 else f"{x:.3g}"


def fmt_ratio(x: float) -> str:
    """A ratio, ``0.312x`` / ``0.00035x`` / ``21.4x`` / ``1,234x``."""
    return f"{x:.3g}x" if x < 10 else (f"{x:.1f}x" if x < 1000 else f"{x:,.0f}x")


def render(header: list[str], rows: list[Row], notes: list[str]) -> str:
    """The header lines, the markdown table of ``rows`` (columns padded) and the notes, as one text."""
    cols = ("measurement", "ours", "reference", "ratio", "target", "")
    cells = [cols] + [(r.measurement, r.ours, r.reference, r.ratio, r.target, r.status) for r in rows]
    w = [max(len(c[i]) for c in cells) for i in range(len(cols))]
    right = (False, True, True, True, False, False)

    def line(c: Sequence[str]) -> str:
        return "| " + " | ".join(s.rjust(w[i]) if right[i] else s.ljust(w[i]) for i, s in enumerate(c)) + " |"

    rule = "|" + "|".join("-" * (w[i] + 1) + ":" if right[i] else "-" * (w[i] + 2) for i in range(len(cols))) + "|"
    table = [line(cells[0]), rule] + [line(c) for c in cells[1:]]
    return "\n".join([*header, "", *table, "", *notes]) + "\n"


# ------------------------------------------------------------------------------------------------------- rows
@dataclass(frozen=True)
class Budget:
    """Sizes of the measurements (``--quick`` shrinks all of them)."""

    repeats: int
    single_steps: int
    n_resets: int
    vec_env_steps: int  # env-steps per vector measurement (the step count is this / N, clamped to the two below)
    vec_min_steps: int
    vec_max_steps: int
    mem_steps: int
    jitcdde_s: float  # simulated seconds of the jitcdde comparison
    sb3_timesteps: int
    sb3_repeats: int
    accuracy_s: float


FULL = Budget(5, 20_000, 50, 1_000_000, 200, 20_000, 20, 1.0, SB3_ENVS * SB3_N_STEPS * 4, 3, 0.5)
QUICK = Budget(1, 2_000, 5, 20_000, 20, 2_000, 5, 0.1, SB3_ENVS * SB3_N_STEPS, 1, 0.1)


def single_env_rows(b: Budget) -> list[Row]:
    """Row 1: single-env steps/s against CartPole-v1, and the reset time of TurningRandom-v0."""
    turning = gym.make("lathe_env/Turning-v0")
    cartpole = gym.make("CartPole-v1")
    a_turning = np.zeros(1, np.float32)
    a_cartpole = 0
    turning.reset(seed=0)
    cartpole.reset(seed=0)
    # warm-up: numba compilation (or loading from its cache) and the interpreter's first passes
    warm = min(b.single_steps, 5_000)
    steps_per_second(turning, a_turning, warm)
    steps_per_second(cartpole, a_cartpole, warm)
    rate_t, rate_c = medians(
        [
            lambda: steps_per_second(turning, a_turning, b.single_steps),
            lambda: steps_per_second(cartpole, a_cartpole, b.single_steps),
        ],
        b.repeats,
    )
    rnd = gym.make("lathe_env/TurningRandom-v0")
    reset_rnd, reset_fix = medians(
        [lambda: reset_time_ms(rnd, b.n_resets), lambda: reset_time_ms(turning, b.n_resets)], b.repeats
    )
    for env in (turning, cartpole, rnd):
        env.close()
    ratio = rate_t / rate_c
    return [
        Row(
            "single env steps/s, Turning-v0 vs CartPole-v1 (gym.make)",
            fmt_rate(rate_t),
            fmt_rate(rate_c),
            fmt_ratio(ratio),
            f">= {TARGET_RATIO}x",
            pass_miss(ratio >= TARGET_RATIO),
        ),
        Row(
            "single env steps/s, Turning-v0 absolute",
            fmt_rate(rate_t),
            target=f">= {TARGET_RATE:,.0f}",
            status=pass_miss(rate_t >= TARGET_RATE),
        ),
        Row(
            "reset [ms], TurningRandom-v0 vs Turning-v0",
            f"{reset_rnd:.3g}",
            f"{reset_fix:.3g}",
            fmt_ratio(reset_rnd / reset_fix),
        ),
    ]


def vector_rows(b: Budget, dt_control: float) -> list[Row]:
    """Row 2: vector env-steps/s against CartPole's vector env at each N (and, at :data:`VEC_TARGET_N`, against
    the same env with numba on one thread), lathe seconds per wall second, memory per env."""
    rates: list[Row] = []
    sims: list[Row] = []
    mems: list[Row] = []
    for n in VEC_SIZES:
        n_steps = min(b.vec_max_steps, max(b.vec_min_steps, b.vec_env_steps // n))
        a_t = np.zeros((n, 1), np.float32)
        a_c = np.zeros(n, np.int64)

        def make_t(n: int = n) -> gym.vector.VectorEnv[Any, Any, Any]:
            return gym.make_vec("lathe_env/Turning-v0", num_envs=n, vectorization_mode="vector_entry_point")

        def make_c(n: int = n) -> gym.vector.VectorEnv[Any, Any, Any]:
            return gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")

        turning, cartpole = make_t(), make_c()
        turning.reset(seed=0)
        cartpole.reset(seed=0)
        warm = max(1, n_steps // 5)  # warm-up: kernel loading, and from PARALLEL_MIN_ENVS the timing of both kernels
        vector_steps_per_second(turning, a_t, warm)
        vector_steps_per_second(cartpole, a_c, warm)
        at_target = n == VEC_TARGET_N
        measures = [
            functools.partial(vector_steps_per_second, turning, a_t, n_steps),
            functools.partial(vector_steps_per_second, cartpole, a_c, n_steps),
        ]
        if at_target:  # diagnostic: the same env with numba's parallel kernel on one thread
            measures.append(functools.partial(one_thread, vector_steps_per_second, turning, a_t, n_steps))
        rate_t, rate_c, *rate_1 = medians(measures, b.repeats)
        turning.close()
        cartpole.close()
        mem_t = peak_kb_per_env(make_t, a_t, b.mem_steps)
        mem_c = peak_kb_per_env(make_c, a_c, b.mem_steps)
        ratio = rate_t / rate_c
        rates.append(
            Row(
                f"vector env-steps/s, N={n}, Turning-v0 vs CartPole-v1",
                fmt_rate(rate_t),
                fmt_rate(rate_c),
                fmt_ratio(ratio),
                f">= {TARGET_VEC_RATIO}x" if at_target else "-",
                pass_miss(ratio >= TARGET_VEC_RATIO) if at_target else "info",
            )
        )
        if at_target:
            rates.append(
                Row(
                    f"vector env-steps/s, N={n}, Turning-v0 absolute",
                    fmt_rate(rate_t),
                    target=f">= {TARGET_VEC_RATE:,.0f}",
                    status=pass_miss(rate_t >= TARGET_VEC_RATE),
                )
            )
            rates.append(
                Row(
                    f"vector env-steps/s, N={n}, Turning-v0: numba forced to 1 thread vs default",
                    fmt_rate(rate_1[0]),
                    fmt_rate(rate_t),
                    fmt_ratio(rate_1[0] / rate_t),
                )
            )
        sims.append(Row(f"lathe s per wall s, N={n}, Turning-v0 vector env", fmt_rate(rate_t * dt_control)))
        mems.append(
            Row(
                f"peak memory per env [kB], N={n}, Turning-v0 vs CartPole-v1",
                f"{mem_t:.3g}",
                f"{mem_c:.3g}",
                fmt_ratio(mem_t / mem_c),
            )
        )
    return rates + sims + mems


def jitcdde_rows(b: Budget, p: TurningParams, jm: ModuleType) -> list[Row]:
    """Row 3: simulated seconds per wall second, ours (one trajectory; a batch of :data:`BATCH_ENVS`) against
    jitcdde at the two tolerances of its ladder, each with its error against our core at 8x the sub-steps."""
    duration = b.jitcdde_s
    ref = deviation(finer(p, 8), duration)

    core_run(p, 1, 0.05)  # warm-up (both kernels)
    core_run(p, PARALLEL_MIN_ENVS, 0.05)
    dev_1, _ = core_run(p, 1, duration)
    dev_n, _ = core_run(p, BATCH_ENVS, duration)
    err_1 = rel_l2(dev_1[:, 0], ref)
    err_n = max(rel_l2(dev_n[:, e], ref) for e in range(BATCH_ENVS))

    t0 = time.perf_counter()
    dde = jm.build(p)
    compile_s = time.perf_counter() - t0
    discretise_s = statistics.median(_timed(lambda: discretise(p)) for _ in range(5))
    # the ladder, loosest first: (b) the first within TARGET_ERROR, (a) the first no worse than ours
    ladder: list[tuple[float, float]] = []
    for tol in jm.TOL_LADDER:
        ladder.append((tol, rel_l2(jm.run(p, duration, tol, tol, dde=dde)[1], ref)))
        if ladder[-1][1] <= min(err_1, TARGET_ERROR):
            break
    tol_a, err_a = ladder[-1]
    tol_b, err_b = next(((t, e) for t, e in ladder if e <= TARGET_ERROR), ladder[-1])

    def jit_rate(tol: float) -> float:
        return float(duration / jm.run(p, duration, tol, tol, dde=dde)[2])

    # ours at the coarsest sub-step count whose error is within half the target (the accuracy jitcdde's (b) gets)
    coarse = p
    for n_sub in COARSE_SUBSTEPS:
        q = p.replace(sim=p.sim.replace(substeps=n_sub))
        if rel_l2(core_run(q, 1, duration)[0][:, 0], ref) <= 0.5 * TARGET_ERROR:
            coarse = q
            break
    err_c = rel_l2(core_run(coarse, 1, duration)[0][:, 0], ref)

    rate_1, rate_a, rate_b, rate_n, rate_c1, rate_cn = medians(
        [
            lambda: duration / core_run(p, 1, duration)[1],
            lambda: jit_rate(tol_a),
            lambda: jit_rate(tol_b),
            lambda: BATCH_ENVS * duration / core_run(p, BATCH_ENVS, duration)[1],
            lambda: duration / core_run(coarse, 1, duration)[1],
            lambda: BATCH_ENVS * duration / core_run(coarse, BATCH_ENVS, duration)[1],
        ],
        min(b.repeats, 3),
    )
    sub = p.sim.substeps
    rows = [
        Row(
            "set-up [s], not counted below: ours discretise(p) vs jitcdde build(p) (C compilation)",
            f"{discretise_s:.2e}",
            f"{compile_s:.2e}",
            fmt_ratio(discretise_s / compile_s),
        )
    ]
    ours = (("single TurningCore(1)", rate_1), (f"batch TurningCore({BATCH_ENVS})", rate_n))
    theirs = ((f"(a) tol {tol_a:.0e}", rate_a), (f"(b) tol {tol_b:.0e}", rate_b))
    for name_o, rate_o in ours:
        for name_j, rate_j in theirs:
            ratio = rate_o / rate_j
            rows.append(
                Row(
                    f"sim s per wall s, {duration:g} s of cutting: ours {name_o} vs jitcdde {name_j}",
                    fmt_rate(rate_o),
                    fmt_rate(rate_j),
                    fmt_ratio(ratio),
                    f">= {TARGET_JITCDDE_RATIO:.0f}x",
                    pass_miss(ratio >= TARGET_JITCDDE_RATIO),
                )
            )
    n_c = coarse.sim.substeps
    for name_o, rate_o in ((f"single, {n_c} sub-steps", rate_c1), (f"batch({BATCH_ENVS}), {n_c} sub-steps", rate_cn)):
        ratio = rate_o / rate_b
        rows.append(
            Row(
                f"sim s per wall s at error <= 1e-3: ours {name_o} (error {err_c:.1e}) vs jitcdde (b) tol {tol_b:.0e}",
                fmt_rate(rate_o),
                fmt_rate(rate_b),
                fmt_ratio(ratio),
                f">= {TARGET_JITCDDE_RATIO:.0f}x",
                pass_miss(ratio >= TARGET_JITCDDE_RATIO and err_c <= TARGET_ERROR),
            )
        )
    for name_j, err_j in ((f"(a) tol {tol_a:.0e}", err_a), (f"(b) tol {tol_b:.0e}", err_b)):
        rows.append(
            Row(
                f"rel. L2 error vs {8 * sub} sub-steps: ours single ({sub} sub-steps) vs jitcdde {name_j}",
                f"{err_1:.2e}",
                f"{err_j:.2e}",
                fmt_ratio(err_1 / err_j),
                f"both <= {TARGET_ERROR:.0e}",
                pass_miss(err_1 <= TARGET_ERROR and err_j <= TARGET_ERROR),
            )
        )
    rows.append(
        Row(
            f"rel. L2 error vs {8 * sub} sub-steps: ours batch (worst of {BATCH_ENVS} envs) vs ours single",
            f"{err_n:.2e}",
            f"{err_1:.2e}",
            fmt_ratio(err_n / err_1),
            f"<= {TARGET_ERROR:.0e}",
            pass_miss(err_n <= TARGET_ERROR),
        )
    )
    return rows


def sb3_rows(b: Budget) -> list[Row]:
    """Row 4: PPO training timesteps/s on Turning-v0 (adapter; DummyVecEnv) against Pendulum-v1."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from lathe_env.sb3 import make_sb3_vec_env

    torch.set_num_threads(1)  # the same for all three: one thread each, no contention with numba's pool
    venvs = {
        "adapter": make_sb3_vec_env("lathe_env/Turning-v0", n_envs=SB3_ENVS, seed=0),
        "dummy": make_vec_env("lathe_env/Turning-v0", n_envs=SB3_ENVS, seed=0),
        "pendulum": make_vec_env("Pendulum-v1", n_envs=SB3_ENVS, seed=0),
    }
    models = {
        k: PPO("MlpPolicy", v, n_steps=SB3_N_STEPS, batch_size=SB3_BATCH_SIZE, device="cpu", seed=0, verbose=0)
        for k, v in venvs.items()
    }
    for m in models.values():  # warm-up: one rollout and its update
        m.learn(SB3_ENVS * SB3_N_STEPS)

    def rate(m: Any) -> float:
        t0 = time.perf_counter()
        m.learn(b.sb3_timesteps, reset_num_timesteps=True)
        return float(m.num_timesteps / (time.perf_counter() - t0))

    r_a, r_d, r_p = medians([functools.partial(rate, m) for m in models.values()], b.sb3_repeats)
    for v in venvs.values():
        v.close()
    ratio = r_a / r_p
    net = f"MlpPolicy [64,64], {SB3_ENVS} envs, n_steps={SB3_N_STEPS}, batch {SB3_BATCH_SIZE}"
    return [
        Row(
            f"PPO timesteps/s ({net}): Turning-v0 adapter (VecMonitor) vs Pendulum-v1 (DummyVecEnv)",
            fmt_rate(r_a),
            fmt_rate(r_p),
            fmt_ratio(ratio),
            f">= {TARGET_SB3_RATIO}x",
            pass_miss(ratio >= TARGET_SB3_RATIO),
        ),
        Row(
            f"PPO timesteps/s ({net}): Turning-v0 via make_vec_env (DummyVecEnv) vs Pendulum-v1",
            fmt_rate(r_d),
            fmt_rate(r_p),
            fmt_ratio(r_d / r_p),
        ),
        Row(
            "PPO timesteps/s: Turning-v0 adapter vs Turning-v0 DummyVecEnv",
            fmt_rate(r_a),
            fmt_rate(r_d),
            fmt_ratio(r_a / r_d),
        ),
    ]


def accuracy_rows(b: Budget, p: TurningParams) -> list[Row]:
    """Row 5: relative L2 error of ``d - d_eq`` against 8x the sub-steps (reference: the error at 2x)."""
    rows = []
    sub = p.sim.substeps
    for start in ("steady", "entry"):
        ref = deviation(finer(p, 8), b.accuracy_s, start)
        err = rel_l2(deviation(p, b.accuracy_s, start), ref)
        err2 = rel_l2(deviation(finer(p, 2), b.accuracy_s, start), ref)
        label = "steady + 1 um" if start == "steady" else "entry"
        rows.append(
            Row(
                f"rel. L2 error of d - d_eq, {b.accuracy_s:g} s from {label}: {sub} vs {2 * sub} sub-steps "
                f"(against {8 * sub})",
                f"{err:.2e}",
                f"{err2:.2e}",
                fmt_ratio(err / err2),
                f"<= {TARGET_ERROR:.0e}",
                pass_miss(err <= TARGET_ERROR),
            )
        )
    return rows


# ------------------------------------------------------------------------------------------------------- main
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line options ``--quick``, ``--skip-jitcdde``, ``--skip-sb3``, ``--out``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--quick", action="store_true", help="small step counts, one repeat (a smoke test)")
    ap.add_argument("--skip-jitcdde", action="store_true", help="leave out the jitcdde comparison")
    ap.add_argument("--skip-sb3", action="store_true", help="leave out the PPO training rows")
    ap.add_argument("--out", type=Path, default=Path("results/throughput.md"), help="markdown file to write")
    return ap.parse_args(argv)


def header_lines(b: Budget, quick: bool) -> list[str]:
    """Date, machine and versions."""
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        affinity = os.cpu_count() or 0
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "-"
    versions = ", ".join(
        f"{d} {version(d)}"
        for d in ("lathe_env", "numpy", "numba", "gymnasium", "jitcdde", "stable-baselines3", "torch")
    )
    return [
        "# lathe_env throughput" + (" (--quick: smoke test, figures not meaningful)" if quick else ""),
        "",
        f"- date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}",
        f"- machine: {platform.machine()}, {os.cpu_count()} CPUs ({affinity} usable), load average {load}",
        f"- numba threads: {numba.get_num_threads()} (from N >= {PARALLEL_MIN_ENVS} the core picks the faster of its "
        "serial and threaded kernels as it runs); "
        f"BLAS threads: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}",
        f"- python {platform.python_version()}; {versions}",
        f"- medians of {b.repeats} repeat(s) in alternating order (jitcdde: {min(b.repeats, 3)}, "
        f"PPO: {b.sb3_repeats}), after warm-ups; trust the ratios, the machine is shared",
    ]


def main(argv: list[str] | None = None) -> int:
    """Measure, print the table and write it to ``--out``; return 0 (a MISS is reported, not an error)."""
    args = parse_args(argv)
    b = QUICK if args.quick else FULL
    t_start = time.perf_counter()
    header = header_lines(b, args.quick)
    p = lathe_env.default_params()
    rows = single_env_rows(b)
    rows += vector_rows(b, p.sim.dt_control)

    jm = None if args.skip_jitcdde else load_jitcdde_model()
    if jm is not None:
        rows += jitcdde_rows(b, p, jm)
    else:
        why = "--skip-jitcdde" if args.skip_jitcdde else "jitcdde is not importable"
        rows.append(Row("jitcdde comparison", "-", status=f"skipped ({why})"))

    if args.skip_sb3:
        rows.append(Row("PPO training timesteps/s", "-", status="skipped (--skip-sb3)"))
    elif importlib.util.find_spec("stable_baselines3") is None:
        rows.append(Row("PPO training timesteps/s", "-", status="skipped (stable-baselines3 is not importable)"))
    else:
        rows += sb3_rows(b)

    rows += accuracy_rows(b, p)
    notes = [
        f"- control period {p.sim.dt_control * 1e3:g} ms, {p.sim.substeps} sub-steps; lathe s per wall s = "
        "env-steps/s x control period; sim s per wall s of a batch counts the lathe seconds of all its envs.",
        "- jitcdde (a): loosest tolerance of its ladder (rtol = atol, scaled units) with an error no worse than ours; "
        f"(b): loosest with an error <= {TARGET_ERROR:.0e}. Errors: relative L2 of d - d_eq at the control instants "
        "against our core with 8x the sub-steps. Integration only on both sides (set-up row apart).",
        "- accuracy rows: the reference is the error with 2x the sub-steps, so the ratio is the gain of halving the "
        "sub-step (2^p for a method of order p).",
        "- numba-1-thread row: about 1 when the core's choice of kernel is right for the load of the moment; well "
        "above 1 means the threaded kernel was used while other load competed for the cores.",
        f"- total wall time of this run: {time.perf_counter() - t_start:.0f} s",
    ]
    text = render(header, rows, notes)
    print(text, end="")
    atomic_write(args.out, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
