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
2. **Vector env** env-steps/s of the native :class:`lathe_env.envs.vector_env.TurningVectorEnv`
   (``gym.make_vec(..., vectorization_mode="vector_entry_point")``, autoreset ``NEXT_STEP``, constant zero action)
   at N = 1, 16, 256, 1024 against CartPole's native vector env at the same N; simulated lathe seconds per wall
   second (env-steps/s x the control period); and the peak memory per env (:mod:`tracemalloc` around creation,
   reset and a few steps of the N-env vector env, peak / N; numpy registers its buffers with tracemalloc) against
   CartPole's vector env. From ``lathe_env.plant.core.PARALLEL_MIN_ENVS`` envs on, the core times its serial and
   its threaded kernel as it runs and steps with the faster (a thread pool spin-waiting on busy cores can be far
   slower than one thread); a diagnostic row at N = 256 sets numba to one thread against that default. Each rig
   against the one before it, in the same run (single env, and N = 256 on one thread): Turning-v1 against
   Turning-v0 and Turning-v2 (the Kienzle law and the random force: one power and two noise samples per
   sub-step) against Turning-v1, target >= 0.8x each.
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
   warm-up ``learn`` of one rollout, on Turning-v0 through ``lathe_env.envs.sb3.make_sb3_vec_env`` (our adapter
   under ``VecMonitor``), on Turning-v0 through SB3's ``make_vec_env`` (``DummyVecEnv`` of single envs), and on
   ``Pendulum-v1`` through ``make_vec_env``. torch runs on one thread for all three (``torch.set_num_threads(1)``)
   so that the networks cost the same and do not compete with numba for the two cores. Target: adapter /
   Pendulum >= 0.9 (the environment is not the bottleneck of training).
5. **Accuracy** beside the speed: relative L2 error of ``d - d_eq`` over 0.5 s at the default condition, from the
   ``"steady"`` start (+1 um) and from the ``"entry"`` start, against the same run with 8x the sub-steps; the
   reference column is the error of a run with 2x the sub-steps against the same reference, so the ratio is the
   convergence factor of halving the sub-step (about 8 for a third-order method).

This script is the entry point; the measurements are its sibling modules: ``timing.py`` (step rates, interleaved
medians, peak memory), ``table.py`` (rows, formats, header lines, the markdown text), ``rows_env.py`` (rows 1 and
2), ``rows_sim.py`` (rows 3 and 5) and ``rows_sb3.py`` (row 4).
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
import importlib.util  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

# The measurement groups are this script's sibling modules (bench/ is not a package): importable when the script
# is run (its folder is sys.path[0]) and when it is loaded by path, as the tests do.
_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

from rows_env import single_env_rows, under_load_rows, vector_rows, version_rows  # noqa: E402
from rows_sb3 import SB3_ENVS, SB3_N_STEPS, sb3_rows  # noqa: E402
from rows_sim import TARGET_ERROR, accuracy_rows, jitcdde_rows, load_jitcdde_model  # noqa: E402
from table import Budget, Row, header_lines, render  # noqa: E402

import lathe_env  # noqa: E402  (registers lathe_env/Turning-v0 and lathe_env/TurningRandom-v0)
from lathe_env.atomic import atomic_write  # noqa: E402

#: Sizes of a full run and of a ``--quick`` one (a smoke test, figures not meaningful).
FULL = Budget(5, 20_000, 50, 1_000_000, 200, 20_000, 20, 1.0, SB3_ENVS * SB3_N_STEPS * 4, 3, 0.5)
QUICK = Budget(1, 2_000, 5, 20_000, 20, 2_000, 5, 0.1, SB3_ENVS * SB3_N_STEPS, 1, 0.1)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line options ``--quick``, ``--skip-jitcdde``, ``--skip-sb3``, ``--out``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--quick", action="store_true", help="small step counts, one repeat (a smoke test)")
    ap.add_argument("--skip-jitcdde", action="store_true", help="leave out the jitcdde comparison")
    ap.add_argument("--skip-sb3", action="store_true", help="leave out the PPO training rows")
    ap.add_argument("--out", type=Path, default=Path("results/throughput.md"), help="markdown file to write")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Measure, print the table and write it to ``--out``; return 0 (a MISS is reported, not an error)."""
    args = parse_args(argv)
    b = QUICK if args.quick else FULL
    t_start = time.perf_counter()
    header = header_lines(b, args.quick)
    p = lathe_env.default_params()
    rows = single_env_rows(b)
    rows += vector_rows(b, p.sim.dt_control)
    rows += version_rows(b)
    rows += under_load_rows(b)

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
        "- vector rows at N=256: the target compares one core with one core (numba's kernels on 1 thread, CartPole's "
        "numpy vector env); 'what the other threads add' is the automatic choice on all threads over 1 thread; the "
        "under-load row keeps every core busy with another process and compares the automatic choice with the serial "
        "kernel.",
        f"- total wall time of this run: {time.perf_counter() - t_start:.0f} s",
    ]
    text = render(header, rows, notes)
    print(text, end="")
    atomic_write(args.out, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
