"""Rows 3 and 5 of ``bench/throughput.py``: our core against the independent jitcdde model
(``bench/jitcdde_model.py``, loaded by :func:`load_jitcdde_model`) in simulated seconds per wall second at equal
accuracy, and the accuracy of our core against finer sub-steps."""

from __future__ import annotations

import importlib.util
import statistics
import sys
import time
from pathlib import Path
from types import ModuleType

import numpy as np
from numpy.typing import NDArray
from table import Budget, Row, fmt_rate, fmt_ratio, pass_miss
from timing import _timed, medians

from lathe_env.params import TurningParams
from lathe_env.plant import OUT, PLANT, TurningCore, discretise, simulate, static_equilibrium
from lathe_env.plant.core import PARALLEL_MIN_ENVS, StartMode

FloatArray = NDArray[np.float64]

#: Target for simulated seconds per wall second, ours / jitcdde, at an error no worse than :data:`TARGET_ERROR`.
TARGET_JITCDDE_RATIO = 100.0
#: Largest relative L2 error allowed beside a speed figure.
TARGET_ERROR = 1e-3
#: Sub-step counts tried, coarsest first, for our run at the accuracy the target allows (error <= 1e-3).
COARSE_SUBSTEPS = (2, 3, 4, 5)
#: Envs of the batched jitcdde comparison.
BATCH_ENVS = 1024
#: Perturbation of x_w at t = 0 [m] of the accuracy rows (as in ``bench/jitcdde_model.py``).
PERTURBATION = 1e-6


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
    discretise_s = statistics.median(_timed(lambda: discretise(p, PLANT)) for _ in range(5))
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
