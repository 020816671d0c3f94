"""Every figure function of :mod:`lathe_env.figures` draws a PNG from tiny inputs (no simulation)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lathe_env.evaluation import METRICS, EvalResult, StabilityMap
from lathe_env.figures import (
    fig8_label,
    legend_name,
    new_figure,
    plot_bars,
    plot_controller_lobes,
    plot_fig8,
    plot_learning_curve,
    plot_passive_lobes,
    plot_valve_sweep,
    policy_colors,
    save_png,
)
from lathe_env.params import TurningParams
from lathe_env.stability import Lobes

pytest.importorskip("matplotlib")

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def assert_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > 1000
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temporary file left behind


def record(growth: float, n: int = 400, dt: float = 5e-4) -> dict[str, np.ndarray]:
    """A 147 Hz vibration growing (or decaying) at ``growth`` [1/s], with forces proportional to it."""
    t = dt * np.arange(1, n + 1)
    v = 1e-6 * np.exp(growth * t) * np.sin(2 * np.pi * 147.0 * t)
    return {"t": t, "vibration": v, "F_ext": 1e6 * v, "F_mp": 40.0 + 1e6 * v, "terminated": np.zeros(n, bool)}


def fake_lobes(rpm: np.ndarray, scale: float = 1.0) -> Lobes:
    """Smooth lobes with a minimum per lobe number K (six speeds per K)."""
    b = scale * 1e-4 * (1.5 + np.abs(np.sin(np.pi * rpm / 200.0)))
    lobe = (rpm // 200).astype(np.int64)
    return Lobes(rpm=rpm, b_lim=b, f_chatter=np.full(rpm.shape, 147.0), lobe=lobe)


def test_new_figure_and_save_png(tmp_path: Path) -> None:
    fig = new_figure(2.0, 1.5)
    fig.subplots().plot([0, 1], [1, 0])
    save_png(fig, tmp_path / "a.png")
    assert_png(tmp_path / "a.png")


def test_policy_colors() -> None:
    fixed = {"passive": "tab:red", "pid": "tab:blue"}
    assert policy_colors(["passive", "x", "pid", "y"], fixed) == ["tab:red", "tab:green", "tab:blue", "tab:purple"]
    many = policy_colors(["passive", "pid", *[f"model{i}" for i in range(16)]], fixed)
    assert len(set(many)) == len(many)  # a dozen models and the baselines: no two share a colour
    # the figures know no policy by name: without a palette every name takes the cycle
    assert policy_colors(["passive", "pid"]) == ["tab:green", "tab:purple"]
    assert legend_name("pid") == "pid" and legend_name("pid", {"pid": "PID"}) == "PID"


def test_plot_fig8(tmp_path: Path) -> None:
    traces = [("passive", record(5.0)), ("pid", record(-20.0))]
    plot_fig8(traces, tmp_path / "fig8.png", title="test")
    assert_png(tmp_path / "fig8.png")
    assert fig8_label("pid", traces[1][1]).startswith("pid: RMS of the 2nd half ")


def test_plot_fig8_with_labels_and_colors(tmp_path: Path) -> None:
    plot_fig8(
        [("a", record(5.0)), ("b", record(-5.0))],
        tmp_path / "fig8_passive.png",
        title="passive",
        labels=["a: chatter", "b: stable"],
        colors=["tab:red", "tab:blue"],
    )
    assert_png(tmp_path / "fig8_passive.png")


def test_plot_bars(tmp_path: Path) -> None:
    results = [
        EvalResult(name, [{**{m: v * (1 + k) for m in METRICS}, "chatter": k == 0} for k in range(2)])
        for name, v in (("passive", 2.0), ("pid", 0.1))
    ]
    plot_bars(results, tmp_path / "bars.png", "tiny")
    assert_png(tmp_path / "bars.png")


def test_plot_passive_lobes(tmp_path: Path, p: TurningParams) -> None:
    lb = fake_lobes(np.linspace(1000.0, 2500.0, 76))
    plot_passive_lobes(lb, p, 1.9e-4, tmp_path / "lobes_passive.png")
    assert_png(tmp_path / "lobes_passive.png")


@pytest.mark.parametrize("with_map", [False, True])
def test_plot_controller_lobes(tmp_path: Path, p: TurningParams, with_map: bool) -> None:
    rpm = np.linspace(1000.0, 2500.0, 31)
    smap = None
    if with_map:
        mrpm, mb = np.linspace(1200.0, 2000.0, 4), np.linspace(0.05e-3, 0.6e-3, 3)
        growth = np.outer(mb - 3e-4, np.ones(mrpm.size)) * 1e4
        smap = StabilityMap(
            rpm=mrpm,
            b0=mb,
            growth=growth,
            left_cut=np.zeros(growth.shape, bool),
            f_dominant=np.full(growth.shape, 147.0),
            stable=growth < 0,
        )
    path = tmp_path / "lobes_pid.png"
    plot_controller_lobes(
        p, fake_lobes(rpm), fake_lobes(rpm, 2.0), path, title="t", controller_label="PID", smap=smap, map_name="pid"
    )
    assert_png(path)


def test_plot_valve_sweep(tmp_path: Path) -> None:
    plot_valve_sweep([75.0, 150.0, 300.0], [1.2, 2.0, 2.4], tmp_path / "valve_sweep.png")
    assert_png(tmp_path / "valve_sweep.png")


def test_plot_learning_curve(tmp_path: Path) -> None:
    rows = [{"step": 100.0 * k, "rms_um": 10.0 / (k + 1), "no_chatter": k / 3} for k in range(4)]
    plot_learning_curve(rows, tmp_path / "curve.png", "tiny run")
    assert_png(tmp_path / "curve.png")


@pytest.mark.parametrize(("rms", "scale"), [([7.61, 7.78, 7.7], "linear"), ([10.0, 0.5, 0.01], "log")])
def test_learning_curve_axis_is_log_only_over_a_decade(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, rms: list[float], scale: str
) -> None:
    """A curve inside one decade (a run that stays at the passive level) gets a linear axis, whose labels do
    not collide; one spanning decades a log axis."""
    import lathe_env.figures.training as figures

    saved: list[Any] = []
    monkeypatch.setattr(figures, "save_png", lambda fig, path, **kw: saved.append(fig))
    rows = [{"step": 1e4 * (k + 1), "rms_um": r, "no_chatter": 0.5} for k, r in enumerate(rms)]
    plot_learning_curve(rows, tmp_path / "curve.png", "t")
    (fig,) = saved
    assert fig.axes[0].get_yscale() == scale


def test_bar_groups_put_the_seeds_of_one_set_up_together(tmp_path: Path) -> None:
    """Many models stay readable: one bar per set-up, its seeds' median, not one bar per seed."""
    from lathe_env.figures.benchmark import bar_groups

    def res(name: str, rms: float) -> EvalResult:
        return EvalResult(name, [{**{m: rms for m in METRICS}, "chatter": False}])

    results = [res("passive", 8.0), *(res(f"sac_X_seed{k}", v) for k, v in enumerate((1.0, 3.0, 2.0))), res("lqg", 0.1)]
    bars = bar_groups(results)
    assert [name for name, _ in bars] == ["passive", "sac_X (3 seeds)", "lqg"]
    assert [r.name for r in bars[1][1]] == ["sac_X_seed0", "sac_X_seed1", "sac_X_seed2"]
    plot_bars(results, tmp_path / "bars.png", "grouped")
    assert_png(tmp_path / "bars.png")


def test_a_run_selected_by_the_machinist_gets_the_selection_panel(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the machinist's columns, a second panel shows the removal rate, hollow where a constraint broke, and
    the coil current; a resumed run's rows without them keep the one-panel figure."""
    import lathe_env.figures.training as figures

    saved: list[Any] = []
    monkeypatch.setattr(figures, "save_png", lambda fig, path, **kw: saved.append(fig))
    rows = [{"step": 1e4 * (k + 1), "rms_um": 5.0, "no_chatter": 1.0, "mrr": 7.0 + k, "i_rms_mA": 2.0 * k,
             "feasible": float(k != 1)} for k in range(3)]  # fmt: skip
    plot_learning_curve(rows, tmp_path / "curve.png", "t", selected=3e4)
    lower = saved[0].axes[1]
    hollow = [ln for ln in lower.get_lines() if ln.get_markerfacecolor() == "none"]
    assert len(hollow) == 1 and list(hollow[0].get_ydata()) == [8.0]
    assert lower.get_ylabel().startswith("selection set's MRR")
    plot_learning_curve([{k: v for k, v in r.items() if k in ("step", "rms_um", "no_chatter")} for r in rows],
                        tmp_path / "curve.png", "t")  # fmt: skip
    assert len(saved[1].axes) == 2  # the RMS axis and its twin, no selection panel
