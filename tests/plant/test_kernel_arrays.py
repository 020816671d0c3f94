"""The kernel's one argument structure (:class:`lathe_env.plant.kernel.KernelArrays`): it is the single list of what
the kernel works on (``_step_env`` reads exactly its fields), the core's attributes are its arrays, the compiled
entry points take it, and the serial and threaded kernels that share ``_step_env`` agree bit for bit."""

from __future__ import annotations

import inspect
import re

import numpy as np
import pytest

import lathe_env
from lathe_env.params import TurningParams
from lathe_env.plant import TurningCore, kernel
from lathe_env.plant.kernel import N_SIZE_FIELDS, KernelArrays


def batch(version: int) -> list[TurningParams]:
    """Five envs of one rig version that differ in speed, width of cut and workpiece mass (different delays,
    maps and ring-buffer positions)."""
    p = lathe_env.default_params(version)
    return [
        p,
        p.replace(cut=p.cut.replace(rpm=1300.0, b0=2e-4)),
        p.replace(mech=p.mech.replace(m_w=5.0), cut=p.cut.replace(rpm=1999.0)),
        p.replace(cut=p.cut.replace(rpm=2400.0)),
        p.replace(cut=p.cut.replace(b0=0.0)),
    ]


def test_step_env_reads_exactly_the_fields_of_the_structure() -> None:
    """Every field is read by the body both kernels share, and the body reads the arrays through the structure
    only: a field added but not used, or an input passed around it, fails here."""
    src = inspect.getsource(kernel._step_env.py_func)
    params = list(inspect.signature(kernel._step_env.py_func).parameters)
    assert params == ["e", "a", "u_in", "y"]
    read = set(re.findall(r"\ba\.(\w+)", src))
    assert read == set(KernelArrays._fields)
    for entry in (kernel.step_serial, kernel.step_parallel):
        assert list(inspect.signature(entry.py_func).parameters) == ["a", "u_in"]


def test_the_size_fields_come_first_and_the_rest_are_arrays() -> None:
    """:func:`lathe_env.plant.kernel.step_parallel` passes the first ``N_SIZE_FIELDS`` fields into its parallel
    loop as tuples and the others as one tuple of arrays, and rebuilds the structure in field order."""
    assert KernelArrays._fields[:N_SIZE_FIELDS] == ("dims", "core_dims", "ext", "proc")
    for version in (0, 1, 2):
        a = TurningCore(2, lathe_env.default_params(version)).arrays
        assert all(isinstance(v, tuple) for v in a[:N_SIZE_FIELDS])
        assert all(isinstance(v, np.ndarray) and v.flags.c_contiguous for v in a[N_SIZE_FIELDS:])


@pytest.mark.parametrize("version", [0, 1, 2])
def test_the_core_attributes_are_the_kernel_arrays(version: int) -> None:
    """``core.x``, ``core.buf``, ... are the structure's own arrays, also after the ring buffer grows (the one
    array that is ever replaced)."""
    p = lathe_env.default_params(version)
    core = TurningCore(2, p)
    for name in KernelArrays._fields:
        assert getattr(core, name) is getattr(core.arrays, name), name
    old = core.buf
    core.set_params(1, p.replace(cut=p.cut.replace(rpm=300.0)))
    assert core.buf.shape[1] > old.shape[1]
    for name in KernelArrays._fields:
        assert getattr(core, name) is getattr(core.arrays, name), name
    core.reset(1, "entry")
    core.step(np.ones(2))
    assert core.t[1] > 0.0 and np.all(np.isfinite(core.buf))


@pytest.mark.parametrize("version", [0, 1])
def test_serial_and_threaded_kernels_give_the_same_bits(version: int) -> None:
    """The serial kernel and the threaded one, from the same states and with the same voltages (saturating now
    and then), leave the same bits in every field of the structure."""
    ps = batch(version) * 4  # 20 envs: enough for the threaded kernel to split them over its threads
    n = len(ps)
    cores = [TurningCore(n, ps, parallel=False), TurningCore(n, ps, parallel=True)]
    for core in cores:
        for e in range(n):
            core.reset(e, "steady" if e % 2 else "entry", 1e-6 * (e % 3))
    volts = np.random.default_rng(7).uniform(-1.5, 1.5, size=(300, n)) * cores[0].u_max
    for u in volts:
        for core in cores:
            core.step(u)
    for name in KernelArrays._fields:
        assert np.array_equal(getattr(cores[0], name), getattr(cores[1], name)), name
    assert cores[0].out[:, 0].std() > 0.0  # the envs did move, differently


def test_the_kernels_are_compiled_for_the_structure() -> None:
    """compile_kernel finds the overload for the structure's exact types and returns its entry point (not the
    dispatcher, which would type every field of the structure on every call)."""
    core = TurningCore(1, lathe_env.default_params(0), parallel=False)
    core.step(np.zeros(1))
    assert core._compiled[0] is not None and core._compiled[0] is not kernel.step_serial
