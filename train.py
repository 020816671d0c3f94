"""Score, compare and tune chatter controllers of lathe_env on the fixed evaluation protocol (CleanRL style).

Subcommands (one ``@dataclass`` config each; ``python train.py COMMAND --help`` lists its fields)::

    python train.py evaluate --policy passive|pid|PATH.zip [--out results] [--reduced]
    python train.py benchmark [--out results] [--reduced] [--models models]
    python train.py tune-pid [--trials N] [--seed S] [--out agents/pid_gains.json] [--method optuna|de]
    python train.py sweep --algo sac|td3|ppo|pid [--trials N] [--study NAME] [--storage URL] [--out runs/sweeps]
    python train.py train --algo sac --env lathe_env/TurningRandom-v0 [--timesteps N] [--seed S] [--out runs]
                          [--resume] [--save-to models]

``evaluate`` scores one policy with :func:`lathe_env.evaluation.evaluate` and writes ``OUT/eval_<name>.csv``;
``benchmark`` scores the passive holder, the cascade PID and every SB3 model under ``--models`` and writes
``OUT/benchmark.md``, ``OUT/benchmark_runs.csv``, ``OUT/fig8.png`` and ``OUT/benchmark_bars.png``; ``tune-pid``
tunes the PID gains (:func:`agents.pid.tune`); ``train`` trains an SB3 agent (:mod:`agents.training`). Every
result file is written atomically (temporary file in the same folder, then :func:`os.replace`).
"""

from __future__ import annotations

import argparse
import ast
import csv
import dataclasses
import inspect
import io
import itertools
import math
import re
import shlex
import sys
import textwrap
import time
import types
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.sweep import SweepConfig
from agents.training import TrainConfig
from lathe_env import __version__
from lathe_env.atomic import atomic_write
from lathe_env.evaluation import (
    CHATTER_GROWTH,
    CHATTER_RMS_UM,
    EvalProtocol,
    EvalResult,
    PassivePolicy,
    Policy,
    default_protocol,
    evaluate,
    record_episode,
)
from lathe_env.params import TurningParams, default_params
from lathe_env.stability import b_lim

#: The reduced protocol of ``--reduced`` (tests and quick checks): 2 speeds x 2 widths of cut x 1 seed, 0.3 s.
REDUCED_PROTOCOL = EvalProtocol(rpm_grid=(1300.0, 1900.0), b_ratios=(0.7, 1.6), seeds=(0,), episode_s=0.3)

#: Table columns: metric key of :data:`lathe_env.evaluation.METRICS`, header, decimals.
TABLE_METRICS = (
    ("rms_um", "RMS [um]", 2),
    ("peak_um", "peak [um]", 2),
    ("settling_s", "settling [s]", 3),
    ("u_rms_V", "u_rms [V]", 2),
    ("sat_frac", "sat_frac", 3),
)


class CLIError(Exception):
    """A bad command-line value or an unusable input file: printed as ``error: ...``, exit ``code``."""

    def __init__(self, message: str, code: int = 2) -> None:
        super().__init__(message)
        self.code = code


# ---------------------------------------------------------------------------------------------------- configs
@dataclass
class EvaluateArgs:
    """Score one policy on the evaluation protocol (lathe_env.evaluation) and write OUT/eval_<name>.csv."""

    policy: str
    """'passive' (valve voltage 0), 'pid' (agents.pid.CascadePID with the tuned gains) or the path of a
    Stable-Baselines3 model .zip (algorithm from the file name prefix ppo_/sac_/td3_/a2c_/recurrentppo_, else
    PPO, SAC, TD3 are tried; the policy's name is the file stem)"""
    out: str = "results"
    """output folder"""
    reduced: bool = False
    """use the reduced protocol (1300, 1900 rpm x b0 = 0.7, 1.6 x the passive floor x seed 0, 0.3 s: 4 runs)
    instead of the default one (60 runs), for tests"""


@dataclass
class BenchmarkArgs:
    """Score passive, pid and every SB3 model under --models; write the table, all runs and the figures."""

    out: str = "results"
    """output folder: benchmark.md, benchmark_runs.csv, fig8.png, benchmark_bars.png"""
    reduced: bool = False
    """use the reduced protocol (1300, 1900 rpm x b0 = 0.7, 1.6 x the passive floor x seed 0, 0.3 s: 4 runs per
    policy), for tests"""
    models: str = "models"
    """folder searched (recursively) for SB3 model .zip files; skipped when it does not exist"""


@dataclass
class TunePidArgs:
    """Tune the cascade PID gains on training conditions (an Optuna sweep with --algo pid, or agents.pid.tune's
    differential evolution) and print them."""

    trials: int | None = None
    """objective evaluations (default: 100 trials of the sweep; the default of agents.pid.tune with --method de)"""
    seed: int = 0
    """seed of the training conditions and the optimiser"""
    out: str = "agents/pid_gains.json"
    """gains file to write (CascadePID() reads agents/pid_gains.json)"""
    method: str = "optuna"
    """'optuna': `train.py sweep --algo pid` (the space of agents/hyperparams/search_spaces.yml, resumable, and
    shared by workers with --storage); 'de': scipy's differential evolution over the tuner's full bounds (how the
    shipped agents/pid_gains.json was made; the sweep starts from its gains)"""
    storage: str | None = None
    """--method optuna: the study's storage URL (default: SQLite under runs/sweeps/)"""


@dataclass
class LobesArgs:
    """Analytic stability lobes, passive and with the PID, and the stability gain; writes OUT/lobes_pid.png."""

    out: str = "results"
    """output folder"""
    rpm_min: float = 1000.0
    """lowest spindle speed of the diagram [1/min]"""
    rpm_max: float = 2500.0
    """highest spindle speed of the diagram [1/min]"""
    n_rpm: int = 301
    """number of spindle speeds"""
    policy: str = "pid"
    """policy whose simulated stability map is overlaid with --map: 'passive', 'pid' or an SB3 model .zip"""
    map: bool = False
    """also run the simulated stability map of --policy (40 speeds x 30 depths, 15-30 s) and overlay it"""
    map_b_max: float = 0.6
    """largest width of cut of the simulated map [mm] (30 depths from 0.05 mm up to it)"""


@dataclass
class ValveSweepArgs:
    """The stability gain the PID reaches against the servovalve bandwidth (re-tuned per valve)."""

    out: str = "results"
    """output folder: valve_sweep.png, valve_sweep.md"""
    freqs: str = "75,100,150,225,300,450"
    """servovalve natural frequencies omega_n / 2 pi to try [Hz], comma-separated"""
    trials: int = 100
    """tuner evaluations per valve"""


# ------------------------------------------------------------------------------------------- dataclass -> CLI
def field_docs(cls: type) -> dict[str, str]:
    """The docstrings under the fields of dataclass ``cls`` (CleanRL/tyro convention), whitespace collapsed."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError, SyntaxError):  # no source (frozen app): help without field texts
        return {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    docs: dict[str, str] = {}
    for node, nxt in itertools.pairwise(body):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def add_dataclass_arguments(parser: argparse.ArgumentParser, cls: type) -> None:
    """One ``--field-name`` option per field of ``cls``; the field docstring is its help."""
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        typ: Any = hints[f.name]
        flag = "--" + f.name.replace("_", "-")
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        help_text = docs.get(f.name, "")
        if not required and f.default is not None and f.default is not False:  # flags and None say it themselves
            help_text += f" (default: {f.default})" if help_text else f"default: {f.default}"
        kwargs: dict[str, Any] = {"dest": f.name, "help": help_text.replace("%", "%%")}
        if not required:
            kwargs["default"] = f.default
        if typ is bool:
            kwargs["action"] = "store_true" if f.default is False else argparse.BooleanOptionalAction
        else:
            if isinstance(typ, types.UnionType) or typing.get_origin(typ) is typing.Union:
                args = [a for a in typing.get_args(typ) if a is not type(None)]
                if len(args) != 1:
                    raise TypeError(f"{cls.__name__}.{f.name}: unsupported type {typ}")
                typ = args[0]
            kwargs["type"] = typ
            kwargs["metavar"] = f.name.upper()
            kwargs["required"] = required
        parser.add_argument(flag, **kwargs)


# ---------------------------------------------------------------------------------------------------- helpers
def runs_csv(runs: Sequence[dict[str, Any]]) -> str:
    """CSV text of ``runs`` (one row per run, every key that occurs as a column, in first-seen order)."""
    keys = list(dict.fromkeys(k for r in runs for k in r))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    writer.writerows(runs)
    return buf.getvalue()


def _fmt_pm(mean: float, std: float, decimals: int) -> str:
    """``mean ± std`` with ``decimals`` decimals, more for a small mean (3 significant digits, at most 6)."""
    if math.isfinite(mean) and 0 < abs(mean) < 1:
        decimals = min(6, max(decimals, 2 - math.floor(math.log10(abs(mean)))))
    return f"{mean:.{decimals}f} ± {std:.{decimals}f}"


def summary_table(results: Sequence[EvalResult], reference: EvalResult | None = None) -> str:
    """Markdown table, one row per policy: mean ± std of :data:`TABLE_METRICS`, chatter-free runs [%] and, with
    ``reference``, the change of the mean RMS against it [%]."""
    heads = ["policy", "runs", *(h for _, h, _ in TABLE_METRICS), "no chatter"]
    if reference is not None:
        heads.append("RMS vs passive")
    lines = ["| " + " | ".join(heads) + " |", "|---|" + "---:|" * (len(heads) - 1)]
    ref_rms = reference.summary()["rms_um_mean"] if reference is not None else math.nan
    for res in results:
        s = res.summary()
        cells = [res.name, f"{int(s['n_runs'])}"]
        cells += [_fmt_pm(s[f"{k}_mean"], s[f"{k}_std"], d) for k, _, d in TABLE_METRICS]
        cells.append(f"{100.0 * s['no_chatter_frac']:.1f} %")
        if reference is not None:
            if res is reference:
                cells.append("reference")
            elif ref_rms > 0:
                cells.append(f"{100.0 * (s['rms_um_mean'] / ref_rms - 1.0):+.1f} %")
            else:
                cells.append("n/a")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


_SEED_SUFFIX = re.compile(r"_seed\d+$")


def seed_groups(results: Sequence[EvalResult]) -> dict[str, list[EvalResult]]:
    """Results of trained models grouped by name without ``_seed<S>`` (``sac_TurningRandom-v0``: its seeds)."""
    groups: dict[str, list[EvalResult]] = {}
    for res in results:
        if _SEED_SUFFIX.search(res.name):
            groups.setdefault(_SEED_SUFFIX.sub("", res.name), []).append(res)
    return groups


def seed_table(results: Sequence[EvalResult], reference: EvalResult) -> str:
    """Markdown table, one row per trained algorithm: mean and spread (std) over its training seeds of the mean
    RMS, the mean u_rms and the chatter-free fraction, and the changes against ``reference`` (the PID)."""
    ref = reference.summary()
    lines = [
        f"| policy | seeds | RMS [um] | u_rms [V] | no chatter | RMS vs {reference.name} | u_rms vs {reference.name} |",
        "|---|---:|---:|---:|---:|---:|---:|",
        f"| {reference.name} | - | {ref['rms_um_mean']:.3f} | {ref['u_rms_V_mean']:.5f} | "
        f"{100 * ref['no_chatter_frac']:.1f} % | reference | reference |",
    ]
    for name, group in seed_groups(results).items():
        s = [g.summary() for g in group]
        rms = np.array([x["rms_um_mean"] for x in s])
        u = np.array([x["u_rms_V_mean"] for x in s])
        ok = np.array([x["no_chatter_frac"] for x in s])
        lines.append(
            f"| {name} | {len(group)} | {rms.mean():.3f} ± {rms.std():.3f} | {u.mean():.5f} ± {u.std():.5f} | "
            f"{100 * ok.mean():.1f} ± {100 * ok.std():.1f} % | {100 * (rms.mean() / ref['rms_um_mean'] - 1):+.1f} % | "
            f"{100 * (u.mean() / ref['u_rms_V_mean'] - 1):+.1f} % |"
        )
    return "\n".join(lines) + "\n"


def _fmt_list(values: Sequence[float], fmt: str = "g") -> str:
    return ", ".join(format(v, fmt) for v in values)


def protocol_text(proto: EvalProtocol, reduced: bool) -> str:
    """Markdown paragraph describing ``proto`` and the metrics of the table."""
    n_runs = len(proto.rpm_grid) * len(proto.b_ratios) * len(proto.seeds)
    p = default_params()
    n_steps = round(proto.episode_s * p.sim.control_hz)
    which = "the reduced protocol of `--reduced`, for tests only" if reduced else "the default protocol"
    if hasattr(proto, "floor"):
        lo, hi = min(proto.rpm_grid), max(proto.rpm_grid)
        depth = (
            f"the passive floor b_floor = {proto.floor(p) * 1e3:.4f} mm (the smallest analytic passive limit over "
            f"{lo:g}-{hi:g} rpm, nominal machine: the same depths at every speed)"
        )
    else:
        depth = "the analytic passive limit b_lim at that speed (nominal machine)"
    return (
        f"**Protocol** ({which}; `lathe_env.evaluation`): every policy runs the same {n_runs} runs: spindle "
        f"speeds {_fmt_list(proto.rpm_grid)} rpm x widths of cut b0 = {_fmt_list(proto.b_ratios)} x {depth} x "
        f"seeds {_fmt_list(proto.seeds)} (sensor noise only: the passive runs do not depend on the seed). "
        "Each run is one episode of "
        f"`lathe_env/Turning-v0` physics at that condition, {proto.episode_s:g} s ({n_steps} control steps at "
        f"{p.sim.control_hz:g} Hz), started with `{proto.start!r}`"
        + (" (the tool enters the cut at t = 0)" if proto.start == "entry" else "")
        + ", deterministic actions, the measured observation (acceleration and coil current).\n\n"
        "**Metrics** per run, with v = d - d_eq the vibration of the workpiece relative to the tool about the "
        "static equilibrium of steady cutting; the table gives mean ± std over the runs:\n\n"
        "- RMS, peak: RMS and peak |v| over the second half of the episode [um] (`rms_um`, `peak_um`);\n"
        "- settling: end of the last 10 ms window whose RMS exceeds 10 % of the largest window RMS of the run, "
        "the episode length if the vibration never settles [s] (`settling_s`);\n"
        "- u_rms: RMS servovalve voltage [V] (`u_rms_V`); sat_frac: fraction of control steps with the voltage "
        "at the amplifier limit, the spool at its end stop or the relief valve open (`sat_frac`);\n"
        f"- no chatter: runs without chatter [%]; chatter = growth rate of v over the second half "
        f"> {CHATTER_GROWTH:g} 1/s with an RMS above {CHATTER_RMS_UM:g} um (below that it is the sensor-noise "
        "floor of a closed loop), or the tool left the cut, or the damage limit ended the run;\n"
        "- RMS vs passive: change of the mean RMS against the passive holder [%].\n"
    )


# --------------------------------------------------------------------------------------------------- policies
@dataclass
class LoadedPolicy:
    """A policy ready for :func:`lathe_env.evaluation.evaluate`, its name and the env options it needs."""

    name: str
    policy: Policy
    description: str
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)


def _import_pid() -> Any:
    """The ``agents.pid`` module; ``None`` if it does not exist (other import errors propagate)."""
    try:
        import agents.pid as pid_module
    except ModuleNotFoundError as exc:
        if exc.name in ("agents", "agents.pid"):
            return None
        raise
    return pid_module


def _require_pid(what: str) -> Any:
    """The ``agents.pid`` module, or a CLIError (exit 1) naming ``what`` needed it."""
    mod = _import_pid()
    if mod is None:
        raise CLIError(f"{what}: agents/pid.py does not exist (agents.pid cannot be imported)", code=1)
    return mod


def load_pid() -> LoadedPolicy:
    """``agents.pid.CascadePID()`` with the tuned default gains."""
    mod = _require_pid("--policy 'pid'")
    pid = mod.CascadePID()
    gains_file = getattr(mod, "GAINS_FILE", None)
    if gains_file is not None and not Path(gains_file).exists():
        source = f"built-in default gains ({Path(gains_file).name} not found; run `python train.py tune-pid`)"
    else:
        source = "tuned gains of agents/pid_gains.json"
    gains = getattr(pid, "gains", None)
    if gains is not None and dataclasses.is_dataclass(gains) and not isinstance(gains, type):
        source += ": " + ", ".join(f"{k} = {v:.4g}" for k, v in dataclasses.asdict(gains).items())
    return LoadedPolicy("pid", pid, f"`agents.pid.CascadePID()`, the paper's cascade PID with the {source}")


def load_sb3(path: Path) -> LoadedPolicy:
    """An SB3 model from ``path`` through :func:`agents.sb3.load_policy` (sidecar, or name prefix)."""
    if not path.is_file():
        raise CLIError(f"--policy {str(path)!r}: no such model file")
    try:
        from agents.sb3 import load_policy as load_sb3_policy

        pol = load_sb3_policy(path)
    except ValueError as exc:
        raise CLIError(str(exc), code=1) from exc
    opts = f", env options {pol.env_kwargs}" if pol.env_kwargs else ""
    norm = ", observations normalised as in training" if pol.normalization is not None else ""
    residual = f", residual on the PID (+-{pol.residual_volts * 1e3:g} mV)" if pol.residual_volts else ""
    desc = f"SB3 {pol.algo.upper()} model `{path}`{opts}{norm}{residual}"
    return LoadedPolicy(pol.name, pol, desc, pol.env_kwargs)


def load_policy(spec: str) -> LoadedPolicy:
    """``passive``, ``pid`` or the path of an SB3 model ``.zip``; anything else is a :class:`CLIError`."""
    if spec == "passive":
        return LoadedPolicy(
            "passive", PassivePolicy(), "valve voltage 0 at every step (the oil column is a closed hydraulic spring)"
        )
    if spec == "pid":
        return load_pid()
    path = Path(spec)
    if path.suffix.lower() == ".zip":
        return load_sb3(path)
    raise CLIError(f"unknown --policy {spec!r}: expected 'passive', 'pid' or the path of an SB3 model .zip")


def run_evaluation(lp: LoadedPolicy, proto: EvalProtocol) -> EvalResult:
    """:func:`lathe_env.evaluation.evaluate` with a progress bar, under the policy's name."""
    return evaluate(lp.policy, proto, name=lp.name, progress=True, env_kwargs=lp.env_kwargs or None)


# -------------------------------------------------------------------------------------------------- plotting
def _new_figure(width: float, height: float) -> Any:
    """A matplotlib ``Figure`` on an Agg canvas (no pyplot, no global backend state)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise CLIError("benchmark figures need matplotlib: pip install 'lathe_env[plot]'", code=1) from exc
    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _save_png(fig: Any, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    atomic_write(path, buf.getvalue())


def _envelope(t: NDArray[Any], v: NDArray[Any], window_s: float = 0.01) -> tuple[NDArray[Any], NDArray[Any]]:
    """Peak ``|v|`` in consecutive windows of ``window_s`` and the window centres."""
    dt = float(t[1] - t[0]) if len(t) > 1 else window_s
    n = max(1, round(window_s / dt))
    m = len(t) // n
    peaks = np.abs(v[: m * n]).reshape(m, n).max(axis=1)
    return t[: m * n].reshape(m, n).mean(axis=1), peaks


#: Colours of the named policies (others cycle through the tab palette).
POLICY_COLORS = {"passive": "tab:red", "pid": "tab:blue"}
_CYCLE = ("tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


def policy_colors(names: Sequence[str]) -> list[str]:
    """A colour per policy: fixed for passive and pid, cycling for the others."""
    out, k = [], 0
    for name in names:
        if name in POLICY_COLORS:
            out.append(POLICY_COLORS[name])
        else:
            out.append(_CYCLE[k % len(_CYCLE)])
            k += 1
    return out


def plot_fig8(traces: Sequence[tuple[str, dict[str, NDArray[Any]]]], params: TurningParams, path: Path) -> None:
    """The paper's Fig. 8 at ``params``: d - d_eq [um], F_ext [N] and F_mp [N] over time, one line per policy,
    with the 10 ms envelope of the vibration on a log scale as an inset of the top panel."""
    limit = float(b_lim(params, params.cut.rpm))
    fig = _new_figure(9.0, 8.6)
    axes = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": (1.5, 1.0, 1.0)})
    colors = dict(zip([name for name, _ in traces], policy_colors([name for name, _ in traces]), strict=True))
    t_end = max(float(rec["t"][-1]) for _, rec in traces)
    panels = ((axes[0], "vibration", 1e6), (axes[1], "F_ext", 1.0), (axes[2], "F_mp", 1.0))
    for ax, key, scale in panels:
        # the trace with the largest swing first, so that a small one stays visible on top of it
        order = sorted(traces, key=lambda tr: -float(np.ptp(tr[1][key])))
        for z, (name, rec) in enumerate(order):
            label = None
            if key == "vibration":
                v = rec["vibration"]
                rms = 1e6 * float(np.sqrt(np.mean(v[len(v) // 2 :] ** 2)))
                label = f"{name}: RMS of the 2nd half {rms:.2f} µm"
                if bool(np.asarray(rec["terminated"]).any()):
                    label += f", damage limit at {rec['t'][-1]:.3f} s"
            ax.plot(rec["t"], rec[key] * scale, color=colors[name], lw=0.6, label=label, zorder=2 + z)
    axes[0].set_ylabel("workpiece rel. to tool\n$d - d_{eq}$ [µm]")
    axes[1].set_ylabel("actuator force\n$F_{ext} = A_p P_L$ [N]")
    axes[2].set_ylabel("cutting force\n$F_{mp}$ [N]")
    axes[2].set_xlabel("time since the tool entered the cut, t [s]")
    handles, labels = axes[0].get_legend_handles_labels()
    order_names = [name for name, _ in traces]
    pairs = sorted(zip(handles, labels, strict=True), key=lambda hl: order_names.index(hl[1].split(":")[0]))
    axes[0].legend(
        [h for h, _ in pairs],
        [lab for _, lab in pairs],
        loc="lower center",
        bbox_to_anchor=(0.5, 1.0),
        ncol=len(pairs),
        fontsize=8,
        frameon=False,
    )
    fig.suptitle(
        f"Fig. 8 at the Turning-v0 default: {params.cut.rpm:.0f} rpm, $b_0$ = {params.cut.b0 * 1e3:.4f} mm = "
        f"{params.cut.b0 / limit:.2f} x $b_{{lim}}$; tool enters the cut at t = 0, seed 0",
        fontsize=10,
    )
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[2].set_xlim(0.0, t_end)
    # inset over t in [0.09, 0.42] t_end, upper 40 % of the panel: raise the top so the traces stay below it
    box = (0.09, 0.58, 0.33, 0.38)
    amp = max(float(np.max(np.abs(rec["vibration"]))) for _, rec in traces) * 1e6 * 1.05
    under = 0.0
    for _, rec in traces:
        t = rec["t"]
        sel = (t >= box[0] * t_end) & (t <= (box[0] + box[2]) * t_end)
        if sel.any():
            under = max(under, float(np.max(rec["vibration"][sel])) * 1e6)
    y_lo = -amp
    y_hi = max(amp, y_lo + (under - y_lo) / (box[1] - 0.03))
    axes[0].set_ylim(y_lo, y_hi)
    ins = axes[0].inset_axes(box)
    for name, rec in traces:
        tc, pk = _envelope(rec["t"], rec["vibration"])
        ins.semilogy(tc, np.maximum(pk, 1e-12) * 1e6, color=colors[name], lw=1.0)
    ins.text(0.5, 0.95, "10 ms envelope [µm], log scale", transform=ins.transAxes, ha="center", va="top", fontsize=7)
    lo, hi = ins.get_ylim()
    ins.set_ylim(lo, hi * 10.0)  # headroom for the caption
    ins.set_xlim(0.0, t_end)
    ins.set_xticklabels([])
    ins.tick_params(labelsize=7)
    ins.grid(alpha=0.3, which="both")
    fig.align_ylabels(axes)
    fig.tight_layout()
    _save_png(fig, path)


def plot_bars(results: Sequence[EvalResult], path: Path, title: str) -> None:
    """Bar chart per policy: mean RMS and peak vibration, RMS voltage and chatter-free runs, error bars = std."""
    names = [r.name for r in results]
    colors = policy_colors(names)
    panels: list[tuple[str, str, Callable[[dict[str, Any]], float], float | None]] = [
        ("RMS vibration, 2nd half", "[µm]", lambda r: float(r["rms_um"]), None),
        ("peak vibration, 2nd half", "[µm]", lambda r: float(r["peak_um"]), None),
        ("RMS servovalve voltage", "[V]", lambda r: float(r["u_rms_V"]), None),
        ("chatter-free runs", "[%]", lambda r: 0.0 if r["chatter"] else 100.0, 100.0),
    ]
    fig = _new_figure(max(10.0, 2.0 * (0.65 * len(results) + 1.2)), 7.0)
    axes = fig.subplots(2, 2)
    x = np.arange(len(results))
    for ax, (label, unit, get, top) in zip(axes.flat, panels, strict=True):
        vals = [np.array([get(run) for run in res.runs], dtype=float) for res in results]
        mean = np.array([float(np.mean(v)) for v in vals])
        std = np.array([float(np.std(v)) for v in vals])
        lower = np.minimum(std, mean)  # the quantities are >= 0: clip the bars at the physical range
        upper = std if top is None else np.minimum(std, top - mean)
        ax.bar(x, mean, color=colors, alpha=0.85, yerr=np.vstack([lower, upper]), capsize=5, ecolor="black")
        y_max = float(np.max(mean + upper)) if len(mean) else 1.0
        y_max = top * 1.12 if top is not None else (y_max * 1.15 if y_max > 0 else 1.0)
        for xi, m, up in zip(x, mean, upper, strict=True):
            ax.text(xi, m + up + 0.015 * y_max, f"{m:.3g}", ha="center", va="bottom", fontsize=8)
        ax.set_ylim(0.0, y_max)
        ax.set_title(label, fontsize=10)
        ax.set_ylabel(unit)
        ax.set_xticks(x)
        if len(names) > 3:
            ax.set_xticklabels(names, rotation=30, ha="right", rotation_mode="anchor")
        else:
            ax.set_xticklabels(names)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    _save_png(fig, path)


# -------------------------------------------------------------------------------------------------- commands
def _protocol(reduced: bool) -> EvalProtocol:
    return REDUCED_PROTOCOL if reduced else default_protocol()


def _command_line(argv: Sequence[str]) -> str:
    return "python train.py " + shlex.join(argv)


def cmd_evaluate(cfg: EvaluateArgs, argv: Sequence[str]) -> int:
    """``evaluate``: score one policy, write ``OUT/eval_<name>.csv``, print the summary table."""
    lp = load_policy(cfg.policy)
    t0 = time.perf_counter()
    res = run_evaluation(lp, _protocol(cfg.reduced))
    path = Path(cfg.out) / f"eval_{lp.name}.csv"
    atomic_write(path, runs_csv(res.runs))
    print()
    print(f"{lp.name}: {lp.description}")
    print()
    print(summary_table([res]))
    print(f"wrote {path} ({len(res.runs)} runs, {time.perf_counter() - t0:.1f} s)")
    return 0


def _model_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*.zip") if p.is_file()) if folder.is_dir() else []


def cmd_benchmark(cfg: BenchmarkArgs, argv: Sequence[str]) -> int:
    """``benchmark``: passive, pid and the SB3 models of ``--models`` on one protocol; table, runs, figures."""
    t0 = time.perf_counter()
    out = Path(cfg.out)
    proto = _protocol(cfg.reduced)
    policies = [load_policy("passive")]
    if _import_pid() is None:
        print("warning: agents.pid cannot be imported; the benchmark runs without the PID", file=sys.stderr)
    else:
        policies.append(load_pid())
    used = {lp.name for lp in policies}
    for f in _model_files(Path(cfg.models)):
        lp = load_sb3(f)
        if lp.name in used:  # same stem twice (or a model called passive/pid): name it by its relative path
            lp.name = f.relative_to(cfg.models).with_suffix("").as_posix()
        used.add(lp.name)
        policies.append(lp)

    results = [run_evaluation(lp, proto) for lp in policies]
    passive = results[0]

    runs = [run for res in results for run in res.runs]
    atomic_write(out / "benchmark_runs.csv", runs_csv(runs))

    table = summary_table(results, reference=passive)
    pid_res = next((r for r in results if r.name == "pid"), None)
    by_seed = seed_table(results, pid_res) if pid_res is not None and seed_groups(results) else ""
    command = _command_line(argv)
    md = [
        "# Benchmark: active chatter suppression on lathe_env/Turning-v0",
        "",
        f"Produced by `{command}` (lathe_env {__version__}); every run is in `benchmark_runs.csv`.",
        "",
        protocol_text(proto, cfg.reduced),
        "**Policies**:",
        "",
        *(f"- {lp.name}: {lp.description}" for lp in policies),
        "",
        table,
        *(
            [
                "**Trained agents over their training seeds** (mean ± std over the seeds of each seed's mean over the "
                "runs; the changes are of the means against the PID):",
                "",
                by_seed,
            ]
            if by_seed
            else []
        ),
        "Figures: `fig8.png` (the paper's Fig. 8 at the default condition of Turning-v0, passive vs PID), "
        "`benchmark_bars.png` (the means of the table, error bars = std over the runs).",
        "",
    ]
    atomic_write(out / "benchmark.md", "\n".join(md))

    p = default_params()
    fig_policies = [lp for lp in policies if lp.name in ("passive", "pid")]
    trained = [(res.summary()["rms_um_mean"], i) for i, res in enumerate(results) if policies[i] not in fig_policies]
    if trained:  # the trained model with the lowest mean RMS joins the figure
        fig_policies.append(policies[min(trained)[1]])
    # the trace starts at tool entry whatever start the policy was trained with (the reset option overrides it)
    traces = [
        (lp.name, record_episode(lp.policy, p, 0, "entry", **{k: v for k, v in lp.env_kwargs.items() if k != "start"}))
        for lp in fig_policies
    ]
    plot_fig8(traces, p, out / "fig8.png")
    n_runs = len(passive.runs)
    plot_bars(
        results,
        out / "benchmark_bars.png",
        f"{'reduced' if cfg.reduced else 'default'} evaluation protocol, {n_runs} runs per policy; "
        "error bars: std over the runs (clipped at the physical range)",
    )

    print()
    print(table)
    if by_seed:
        print(by_seed)
    files = ("benchmark.md", "benchmark_runs.csv", "fig8.png", "benchmark_bars.png")
    print(f"results in {out.resolve()}/: {', '.join(files)}")
    print(f"({len(policies)} policies x {n_runs} runs, {time.perf_counter() - t0:.1f} s)")
    return 0


def cmd_tune_pid(cfg: TunePidArgs, argv: Sequence[str]) -> int:
    """``tune-pid``: :func:`agents.pid.tune`, then print the gains with their units."""
    mod = _require_pid("tune-pid")
    if cfg.method not in ("optuna", "de"):
        raise CLIError(f"--method must be 'optuna' or 'de', got {cfg.method!r}")
    if cfg.trials is not None and cfg.trials < 1:
        raise CLIError(f"--trials must be >= 1, got {cfg.trials}")
    t0 = time.perf_counter()
    if cfg.method == "optuna":
        from agents.sweep import SweepConfig, run_sweep

        sweep = SweepConfig(
            algo="pid",
            trials=cfg.trials or 100,
            study=f"tune-pid_seed{cfg.seed}",
            storage=cfg.storage,
            seed=cfg.seed,
            gains_out=cfg.out,
        )
        try:
            run_sweep(sweep, command=_command_line(argv))
        except ValueError as exc:
            raise CLIError(str(exc)) from exc
        gains = mod.PIDGains.load(cfg.out)
    else:
        if cfg.storage is not None:
            raise CLIError("--storage is for --method optuna")
        kwargs: dict[str, Any] = {"seed": cfg.seed, "out": cfg.out, "progress": True}
        if cfg.trials is not None:
            kwargs["n_trials"] = cfg.trials
        gains = mod.tune(**kwargs)
    print()
    print("| gain | value | unit |")
    print("|---|---:|---|")
    for f in dataclasses.fields(gains):
        print(f"| {f.name} | {getattr(gains, f.name):.6g} | {f.metadata.get('unit', '')} |")
    print(f"\nwrote {cfg.out} ({time.perf_counter() - t0:.1f} s)")
    return 0


def cmd_lobes(cfg: LobesArgs, argv: Sequence[str]) -> int:
    """``lobes``: passive and PID boundaries (analytic, sampled PID), the stability gain over 1200-2000 rpm."""
    from lathe_env import stability

    mod = _require_pid("lobes")
    if not (0 < cfg.rpm_min < cfg.rpm_max) or cfg.n_rpm < 2:
        raise CLIError(
            f"need 0 < --rpm-min < --rpm-max and --n-rpm >= 2, got {cfg.rpm_min}, {cfg.rpm_max}, {cfg.n_rpm}"
        )
    p = default_params()
    ctrl = mod.CascadePID(p)
    rpm = np.linspace(cfg.rpm_min, cfg.rpm_max, cfg.n_rpm)
    passive = stability.lobes(p, rpm)
    pid = stability.lobes(p, rpm, controller=ctrl)
    band = (rpm >= 1200.0) & (rpm <= 2000.0)
    gain = float(np.min(pid.b_lim[band]) / np.min(passive.b_lim[band]))
    fig = _new_figure(9.0, 5.0)
    ax = fig.subplots()
    ax.plot(rpm, passive.b_lim * 1e3, color="C3", lw=1.6, label="passive (valve closed)")
    ax.plot(rpm, pid.b_lim * 1e3, color="C0", lw=1.6, label="cascade PID (tuned gains, sampled at 2 kHz)")
    ax.fill_between(rpm, 0, pid.b_lim * 1e3, color="C0", alpha=0.12)
    ax.fill_between(rpm, 0, passive.b_lim * 1e3, color="C3", alpha=0.12)
    ax.axvspan(1200, 2000, color="0.5", alpha=0.06, lw=0)
    ax.plot(p.cut.rpm, p.cut.b0 * 1e3, "ko", ms=5, label="Turning-v0 default")
    ax.set_xlabel("spindle speed [rpm]")
    ax.set_ylabel("width (depth) of cut $b_0$ [mm]")
    ax.set_ylim(0, 1.15 * float(np.max(np.concatenate([passive.b_lim, pid.b_lim])) * 1e3))
    ax.set_title(
        f"Analytic stability lobes; stability gain over 1200-2000 rpm: {gain:.2f} "
        f"(min b_lim {np.min(pid.b_lim[band]) * 1e3:.3f} vs {np.min(passive.b_lim[band]) * 1e3:.3f} mm)",
        fontsize=10,
    )
    if cfg.map:
        lp = load_policy(cfg.policy)
        mrpm = np.linspace(max(cfg.rpm_min, 1200.0), min(cfg.rpm_max, 2000.0), 40)
        if not (cfg.map_b_max > 0.05):
            raise CLIError(f"--map-b-max must be > 0.05 mm, got {cfg.map_b_max}")
        mb = np.linspace(0.05e-3, cfg.map_b_max * 1e-3, 30)
        t0 = time.perf_counter()
        smap = stability.stability_map(lp.policy, p, mrpm, mb, progress=True, env_kwargs=lp.env_kwargs)
        print(f"stability map of {lp.name}: 30 x 40 points in {time.perf_counter() - t0:.1f} s")
        R, B = np.meshgrid(mrpm, mb * 1e3)
        ax.scatter(R[smap.stable], B[smap.stable], s=6, marker="o", color="0.3", label=f"{lp.name}: simulated stable")
        ax.scatter(R[~smap.stable], B[~smap.stable], s=8, marker="x", color="C1", label=f"{lp.name}: simulated chatter")
        ax.set_ylim(0, max(ax.get_ylim()[1], 1.05 * cfg.map_b_max))
        edge = smap.boundary()
        ax.plot(mrpm, edge * 1e3, color="C2", lw=1.4, label=f"{lp.name}: simulated boundary")
        floor = float(np.min(passive.b_lim[band]))
        if np.all(np.isfinite(edge)):
            print(
                f"simulated stability gain of {lp.name} (min boundary over {mrpm[0]:.0f}-{mrpm[-1]:.0f} rpm / "
                f"passive floor): {np.min(edge) / floor:.3f} (min boundary {np.min(edge) * 1e3:.4f} mm)"
            )
        else:
            print(f"{lp.name}: the map has speeds without a boundary inside its grid (stable at 0.6 mm or at 0.05 mm)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=9)
    name = "lobes_pid.png" if not cfg.map or cfg.policy == "pid" else f"lobes_{Path(cfg.policy).stem}.png"
    _save_png(fig, Path(cfg.out) / name)
    print("| rpm | passive b_lim [mm] | PID b_lim [mm] | ratio |")
    print("|---:|---:|---:|---:|")
    for r in (1200.0, 1400.0, 1600.0, 1800.0, 2000.0):
        bp, bc = float(stability.b_lim(p, r)), float(stability.b_lim(p, r, controller=ctrl))
        print(f"| {r:.0f} | {bp * 1e3:.4f} | {bc * 1e3:.4f} | {bc / bp:.2f} |")
    print(f"\nstability gain (min over 1200-2000 rpm, PID / passive): {gain:.3f}")
    print(f"wrote {Path(cfg.out).resolve() / name}")
    return 0


def cmd_valve_sweep(cfg: ValveSweepArgs, argv: Sequence[str]) -> int:
    """``valve-sweep``: :func:`agents.pid.valve_sweep`, a table and a plot of the stability gain."""
    mod = _require_pid("valve-sweep")
    try:
        freqs = tuple(float(x) for x in cfg.freqs.split(","))
    except ValueError as exc:
        raise CLIError(f"--freqs must be comma-separated numbers, got {cfg.freqs!r}") from exc
    if not freqs or any(not (f > 0) for f in freqs) or cfg.trials < 1:
        raise CLIError(f"--freqs must be > 0 and --trials >= 1, got {cfg.freqs!r}, {cfg.trials}")
    t0 = time.perf_counter()
    rows = mod.valve_sweep(freqs, n_trials=cfg.trials, progress=True)
    lines = [
        "# Stability gain of the cascade PID against the servovalve bandwidth",
        "",
        f"Produced by `{_command_line(argv)}`: for each valve natural frequency the PID is re-tuned "
        f"({cfg.trials} evaluations) for the stability gain of the nominal machine (minimum analytic b_lim over "
        "1200-2000 rpm with the PID over the passive one). The default valve is 150 Hz. Each search starts from "
        "the better of the shipped gains and the previous valve's best, so the points are lower bounds of what a "
        "cascade PID can reach.",
        "",
        "| valve [Hz] | stability gain | kp_a | ki_a | kd_a | kp_i |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        g = r["gains"]
        cells = (
            f"{r['valve_hz']:g}",
            f"{r['stability_gain']:.3f}",
            *(f"{v:.3g}" for v in (g.kp_a, g.ki_a, g.kd_a, g.kp_i)),
        )
        lines.append("| " + " | ".join(cells) + " |")
    table = "\n".join(lines[-(len(rows) + 2) :])
    atomic_write(Path(cfg.out) / "valve_sweep.md", "\n".join(lines) + "\n")
    fig = _new_figure(6.5, 4.0)
    ax = fig.subplots()
    ax.plot([r["valve_hz"] for r in rows], [r["stability_gain"] for r in rows], "o-", color="C0")
    ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
    ax.axvline(147.0, color="C3", lw=0.8, ls=":", label="chatter frequency (147 Hz)")
    ax.axvline(150.0, color="0.3", lw=0.8, ls="-.", label="default valve (150 Hz)")
    ax.set_xlabel("servovalve natural frequency $\\omega_n / 2\\pi$ [Hz]")
    ax.set_ylabel("stability gain (min b_lim PID / passive)")
    ax.set_title("Stability gain of the cascade PID, re-tuned for each valve (lower bounds)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save_png(fig, Path(cfg.out) / "valve_sweep.png")
    print(table)
    print(f"\nwrote {Path(cfg.out).resolve()}/valve_sweep.md, valve_sweep.png ({time.perf_counter() - t0:.0f} s)")
    return 0


def cmd_train(cfg: Any, argv: Sequence[str]) -> int:
    """``train``: :func:`agents.training.train` (one run; ``--resume`` continues it)."""
    from agents.training import train

    try:
        res = train(cfg, command=_command_line(argv))
    except ValueError as exc:
        raise CLIError(str(exc)) from exc
    last = res.evaluations[-1]
    print()
    resumed = f", resumed from step {res.resumed_from}" if res.resumed_from is not None else ""
    print(f"{res.model_path} ({res.num_timesteps} steps, {res.wall_s:.0f} s{resumed})")
    print(
        f"held-out evaluation: RMS {last['rms_um']:.3f} um, no chatter {100 * last['no_chatter']:.0f} %, "
        f"u_rms {last['u_rms_V']:.4f} V (all evaluations: {res.run_dir / 'evaluations.csv'})"
    )
    return 0


def cmd_sweep(cfg: SweepConfig, argv: Sequence[str]) -> int:
    """``sweep``: one worker of an Optuna study (:func:`agents.sweep.run_sweep`); start it on several machines
    with one ``--storage`` to share the study."""
    from agents.sweep import run_sweep

    try:
        res = run_sweep(cfg, command=_command_line(argv))
    except ValueError as exc:
        raise CLIError(str(exc)) from exc
    print(f"\nstudy {res.study!r} on {res.storage}: {res.n_finished} finished trials ({res.trials_run} run here)")
    if res.best_value is not None:
        vs = f", baseline {res.baseline_value:.6g}" if res.baseline_value is not None else ""
        print(f"best value {res.best_value:.6g} at trial {res.best_number}{vs} (lower is better)")
    return 0


COMMANDS: dict[str, tuple[type, Callable[[Any, Sequence[str]], int]]] = {
    "evaluate": (EvaluateArgs, cmd_evaluate),
    "benchmark": (BenchmarkArgs, cmd_benchmark),
    "train": (TrainConfig, cmd_train),
    "tune-pid": (TunePidArgs, cmd_tune_pid),
    "lobes": (LobesArgs, cmd_lobes),
    "valve-sweep": (ValveSweepArgs, cmd_valve_sweep),
    "sweep": (SweepConfig, cmd_sweep),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser: one subcommand per entry of :data:`COMMANDS`, options from its config fields."""
    parser = argparse.ArgumentParser(
        prog="python train.py",
        description=(__doc__ or "").split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (cls, _) in COMMANDS.items():
        doc = inspect.getdoc(cls) or ""
        sp = sub.add_parser(name, help=doc, description=doc)
        add_dataclass_arguments(sp, cls)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default: ``sys.argv[1:]``), run the subcommand; 0 on success, 2 on a bad value."""
    args = sys.argv[1:] if argv is None else list(argv)
    ns = build_parser().parse_args(args)
    cls, run = COMMANDS[ns.command]
    cfg = cls(**{f.name: getattr(ns, f.name) for f in dataclasses.fields(cls)})
    try:
        return run(cfg, args)
    except CLIError as exc:
        print(f"python train.py {ns.command}: error: {exc}", file=sys.stderr)
        return exc.code


if __name__ == "__main__":
    raise SystemExit(main())
