"""Single-env throughput of ``lathe_env/Turning-v0``, measured against ``CartPole-v1`` in the same run.

Run with ``.venv/bin/python bench/throughput.py [--steps N] [--repeats R]``.

Both environments are created with :func:`gymnasium.make` (so both carry the default wrappers a user gets)
and stepped with a constant action, resetting whenever an episode terminates or is truncated; resets are part
of the measured time, as they are in a training loop. Both are warmed up first (numba compiles the physics
kernel on first use, and the first steps of any Python loop are slower). Each measurement is then repeated
``R`` times in alternating order (Turning first, then CartPole first, ...) and the median of each is reported.

The machines this runs on are shared and their speed varies from run to run, so an absolute figure says little
on its own: the target that matters is the *ratio* against CartPole, a pure-Python reference environment
measured in the same process, interleaved with the measurement of interest. The absolute target
(>= 50 000 steps/s) is printed for information alongside it.

For information the script also prints the reset time of ``lathe_env/TurningRandom-v0`` (median of 50 resets),
which draws a new machine and cutting condition at every reset and so pays for a matrix exponential and the
analytic stability limit of the drawn machine.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np

import lathe_env  # noqa: F401  (registers lathe_env/Turning-v0 and lathe_env/TurningRandom-v0)

#: Absolute target for Turning-v0 [steps/s].
TARGET_RATE = 50_000.0
#: Target for the ratio Turning-v0 / CartPole-v1 of single-env step rates.
TARGET_RATIO = 0.3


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


def reset_time_ms(env: gym.Env[Any, Any], n_resets: int) -> float:
    """Median wall time of one ``env.reset()`` [ms] over ``n_resets`` resets (after one warm-up reset)."""
    env.reset(seed=0)
    times = []
    for _ in range(n_resets):
        t0 = time.perf_counter()
        env.reset()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def pass_miss(ok: bool) -> str:
    """``"PASS"`` or ``"MISS"``."""
    return "PASS" if ok else "MISS"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line options ``--steps`` and ``--repeats``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--steps", type=int, default=20_000, help="steps per measurement (default 20000)")
    ap.add_argument("--repeats", type=int, default=5, help="measurements per env, median taken (default 5)")
    args = ap.parse_args(argv)
    if args.steps < 1 or args.repeats < 1:
        ap.error("--steps and --repeats must be >= 1")
    return args


def main(argv: list[str] | None = None) -> int:
    """Measure, print the table and the reset time; return 0 (a MISS is reported, not an error)."""
    args = parse_args(argv)
    n_steps: int = args.steps
    repeats: int = args.repeats

    turning = gym.make("lathe_env/Turning-v0")
    cartpole = gym.make("CartPole-v1")
    a_turning = np.zeros(1, np.float32)
    a_cartpole = 0
    turning.reset(seed=0)
    cartpole.reset(seed=0)

    # Warm-up: numba compilation (or loading from its cache) and the interpreter's first passes.
    warm = min(n_steps, 5_000)
    steps_per_second(turning, a_turning, warm)
    steps_per_second(cartpole, a_cartpole, warm)

    rates_t: list[float] = []
    rates_c: list[float] = []
    for r in range(repeats):
        if r % 2 == 0:
            rates_t.append(steps_per_second(turning, a_turning, n_steps))
            rates_c.append(steps_per_second(cartpole, a_cartpole, n_steps))
        else:
            rates_c.append(steps_per_second(cartpole, a_cartpole, n_steps))
            rates_t.append(steps_per_second(turning, a_turning, n_steps))
    turning.close()
    cartpole.close()

    rate_t = statistics.median(rates_t)
    rate_c = statistics.median(rates_c)
    ratio = rate_t / rate_c

    print(f"single-env throughput: {n_steps} steps x {repeats} repeats, median; gym.make, default wrappers")
    print()
    rows = [
        ("lathe_env/Turning-v0", f"{rate_t:,.0f}", f"{min(rates_t):,.0f}-{max(rates_t):,.0f}"),
        ("CartPole-v1", f"{rate_c:,.0f}", f"{min(rates_c):,.0f}-{max(rates_c):,.0f}"),
        ("ratio Turning/CartPole", f"{ratio:.3f}", ""),
    ]
    print(f"| {'env':<22} | {'steps/s':>10} | {'min-max':>17} |")
    print(f"|{'-' * 24}|{'-' * 11}:|{'-' * 18}:|")
    for name, rate, spread in rows:
        print(f"| {name:<22} | {rate:>10} | {spread:>17} |")
    print()
    print(f"| {'target':<32} | {'measured':>10} | {'':<4} |")
    print(f"|{'-' * 34}|{'-' * 11}:|{'-' * 6}|")
    print(f"| {'Turning-v0 >= 50 000 steps/s':<32} | {rate_t:>10,.0f} | {pass_miss(rate_t >= TARGET_RATE)} |")
    print(f"| {'Turning-v0 >= 0.3 x CartPole-v1':<32} | {ratio:>10.3f} | {pass_miss(ratio >= TARGET_RATIO)} |")
    print()
    print("(the ratio is the figure to trust: both rates are measured in this process, interleaved)")

    rnd = gym.make("lathe_env/TurningRandom-v0")
    t_reset = reset_time_ms(rnd, 50)
    rnd.close()
    print()
    print(f"info    TurningRandom-v0 reset: {t_reset:.2f} ms (median of 50 resets)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
