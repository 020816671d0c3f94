"""Wall time of a 40 x 30 simulated stability map for the cascade PID (issue target: under 2 minutes, 2 cores),
and its agreement with the analytic closed-loop lobes, beside the same map for the passive holder.

Run with ``.venv/bin/python bench/stability_map.py [--n-rpm 40] [--n-b 30]``. Not part of the test suite.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import lathe_env
from agents.pid import CascadePID
from lathe_env import stability
from lathe_env.evaluation import PassivePolicy


def main(argv: list[str] | None = None) -> int:
    """Time both maps and print a table: seconds, grid points, misclassified points farther than 5 % from the
    analytic boundary, and the median error of the map's boundary."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n-rpm", type=int, default=40)
    ap.add_argument("--n-b", type=int, default=30)
    args = ap.parse_args(argv)
    p = lathe_env.default_params()
    rpm = np.linspace(1200.0, 2000.0, args.n_rpm)
    b = np.linspace(0.05e-3, 0.6e-3, args.n_b)
    print("| policy | grid | wall [s] | far points | misclassified | boundary error (median) |")
    print("|---|---|---:|---:|---:|---:|")
    for name, pol in (("passive", PassivePolicy()), ("pid", CascadePID(p))):
        t0 = time.perf_counter()
        m = stability.stability_map(pol, p, rpm, b)
        wall = time.perf_counter() - t0
        ana = stability.lobes(p, rpm, controller=None if name == "passive" else pol).b_lim  # type: ignore[arg-type]
        ratio = b[:, None] / ana[None, :]
        far = np.abs(ratio - 1) > 0.05
        wrong = int(np.sum(m.stable[far] != (ratio < 1)[far]))
        err = float(np.nanmedian(np.abs(m.boundary() / ana - 1)))
        print(f"| {name} | {args.n_b} x {args.n_rpm} | {wall:.1f} | {int(far.sum())} | {wrong} | {100 * err:.2f} % |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
