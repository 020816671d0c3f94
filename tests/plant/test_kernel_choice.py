"""The automatic choice between the serial and the threaded kernel (``TurningCore(parallel=None)``), on a fake
clock: the kernels are replaced by stand-ins that take a set time per step, so the choice is tested, not the
machine."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from lathe_env.params import TurningParams
from lathe_env.plant import core as core_mod


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def perf_counter(self) -> float:
        return self.now


def run(monkeypatch: pytest.MonkeyPatch, serial_s: Any, threaded_s: Any, steps: int = 20_000) -> dict[str, float]:
    """Step a 32-env core in auto mode with kernels that take ``serial_s(k)`` / ``threaded_s(k)`` seconds at
    step ``k``; the time spent in each and the steps each took."""
    clock = FakeClock()
    used = {"serial": 0.0, "threaded": 0.0, "n_serial": 0, "n_threaded": 0}
    k = [0]

    def serial(*args: Any) -> None:
        dt = serial_s(k[0])
        clock.now += dt
        used["serial"] += dt
        used["n_serial"] += 1

    def threaded(*args: Any) -> None:
        dt = threaded_s(k[0])
        clock.now += dt
        used["threaded"] += dt
        used["n_threaded"] += 1

    monkeypatch.setattr(core_mod, "_KERNELS", (serial, threaded))
    monkeypatch.setattr(core_mod.time, "perf_counter", clock.perf_counter)
    core = core_mod.TurningCore(32, TurningParams())
    core._compiled = [serial, threaded]  # the fakes stand in for the compiled kernels
    u = np.zeros(32)
    for k[0] in range(steps):
        core.step(u)
    return used


def test_a_slow_threaded_kernel_costs_at_most_a_few_percent(monkeypatch: pytest.MonkeyPatch) -> None:
    # the cores are busy: every threaded step waits 20x as long as a serial one
    used = run(monkeypatch, lambda k: 1e-4, lambda k: 2e-3)
    total = used["serial"] + used["threaded"]
    assert used["threaded"] / total < 0.03
    # so the automatic choice is never more than 3 % slower than the serial kernel alone
    assert total < 1.03 * 20_000 * 1e-4


def test_a_faster_threaded_kernel_is_used(monkeypatch: pytest.MonkeyPatch) -> None:
    used = run(monkeypatch, lambda k: 1e-4, lambda k: 5e-5)
    assert used["n_threaded"] > 0.95 * 20_000


def test_a_threaded_kernel_only_slightly_faster_is_not_worth_it(monkeypatch: pytest.MonkeyPatch) -> None:
    # within the margin the serial kernel stays: a wrong threaded choice costs more than a wrong serial one
    used = run(monkeypatch, lambda k: 1e-4, lambda k: 0.95e-4)
    assert used["n_serial"] > 0.95 * 20_000


def test_the_choice_follows_the_load(monkeypatch: pytest.MonkeyPatch) -> None:
    # the other cores go idle half-way: the threaded kernel becomes 2x faster and is taken up within the probe
    # interval, which is spaced so that probing the slow kernel costs 2 % (3 steps of 2 ms per 3000 serial steps)
    used = run(monkeypatch, lambda k: 1e-4, lambda k: 2e-3 if k < 10_000 else 5e-5)
    assert used["n_threaded"] > 10_000 - 3_500
    # and the busy half cost little: at most a few percent over serial-only there
    assert used["threaded"] - 5e-5 * (used["n_threaded"] - 100) < 0.05 * 10_000 * 1e-4 + 100 * 2e-3
