"""``python train.py response``: what each controller does, as a linear law: the frequency responses of the PID,
the LQG and the tangent law of every trained model of a rig (``agents.linearise``; a residual model's with its base
controller) from each sensor to the valve voltage, the compliance of the loop each closes, and their analytic
stability limits (``OUT/response.md``, ``OUT/response.png``)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.baselines.registry import palette
from lathe_env.atomic import atomic_write
from lathe_env.cli.benchmark import policies_to_score
from lathe_env.cli.common import CLIError, command_line, require_plotting
from lathe_env.params import default_params
from lathe_env.plant.rigs import rig_for


@dataclass
class ResponseArgs:
    """Frequency responses of the PID, the LQG and every trained model of a rig (linearised about the cutting
    equilibrium at the rig's default condition), the closed-loop compliance and the analytic stability limit."""

    out: str = "results/v1"
    """output folder: response.md, response.png"""
    models: str = "models"
    """folder searched for SB3 models of the rig (recurrent models are listed, not linearised)"""
    version: int = dataclasses.field(default=1, metadata={"choices": ("0", "1", "2")})
    """rig version: 0 the paper's idealised rig, 1 the realistic rig, 2 the realistic rig with the real cut"""


#: a gain below this (V per m/s^2, V per mA) is nothing a valve resolves; its phase is rounding noise (the LQG's
#: current gain: nothing but the voltage drives the coil, so the filter barely weighs the current sensor), and
#: its digits change with the host's LAPACK build
NEGLIGIBLE_GAIN = 1e-6


def _fmt_c(c: complex) -> str:
    """``|C| at phase`` of one frequency response value, ``< 1e-06`` for a negligible one."""
    if abs(c) < NEGLIGIBLE_GAIN:
        return f"< {NEGLIGIBLE_GAIN:g}"
    return f"{abs(c):.3g} at {math.degrees(np.angle(c)):+.0f} deg"


def run(cfg: ResponseArgs, argv: Sequence[str]) -> int:
    require_plotting("response")
    from agents.baselines.linearise import LinearisedResidual, linearise  # SB3 and torch: imported when used
    from lathe_env.analysis.frequency import b_lim, closed_loop_frf, frf
    from lathe_env.figures import plot_controller_response

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    p = default_params(cfg.version)
    f = np.geomspace(5.0, 0.5 / p.sim.dt_control, 500)
    w = 2 * np.pi * f
    g_passive = frf(p, w)
    f_chat = float(f[np.argmax(np.abs(g_passive))])
    w_chat = np.array([2 * np.pi * f_chat])
    b_passive = float(b_lim(p, p.cut.rpm))
    controllers: list[tuple[str, Any, str]] = []
    skipped: list[str] = []
    for lp in policies_to_score(Path(cfg.models), cfg.version):
        if lp.name == "passive":
            continue
        if hasattr(lp.policy, "frequency_response"):
            controllers.append((lp.name, lp.policy, "its own linear law"))
            continue
        try:
            lin = linearise(lp.policy, p)
        except ValueError as exc:  # named as the benchmark names it (a model in a subfolder by its path)
            skipped.append(f"{lp.name}: {str(exc).split(': ', 1)[-1]}")
            continue
        how = f"tangent law at the steady cut, {lin.history} steps of history"
        if isinstance(lin, LinearisedResidual):
            how = f"{lin.base_name.upper()} + the network's {how}"
        controllers.append((lp.name, lin, how))
    responses: dict[str, dict[str, Any]] = {}
    compliance: dict[str, Any] = {"passive": g_passive}
    rows = []
    for name, ctrl, how in controllers:
        inputs = ctrl.discrete_state_space().inputs
        responses[name] = dict(zip(inputs, ctrl.frequency_response(w), strict=True))
        try:
            g = closed_loop_frf(p, w, ctrl)
            compliance[name] = g
            peak = f"{float(np.max(np.abs(g))) * 1e6:.3g} at {float(f[np.argmax(np.abs(g))]):.0f} Hz"
        except ValueError as exc:
            peak = f"({exc})"
        try:
            bl = float(b_lim(p, p.cut.rpm, controller=ctrl))
            limit = f"{bl * 1e3:.4g} | {bl / b_passive:.2f}"
        except ValueError as exc:  # a tangent law that does not hold the eliminator even without cutting
            limit = f"{exc} | -"
        at = dict(zip(inputs, (c[0] for c in ctrl.frequency_response(w_chat)), strict=True))
        acc = "a_w" if "a_w" in at else "a_meas"
        s_dc = ""
        if "stroke" in inputs:
            s_dc = f"{abs(ctrl.frequency_response(np.array([2 * np.pi * 1.0]))[inputs.index('stroke')][0]) * 1e-3:.3g}"
        rows.append(
            f"| {name} | {how} | {_fmt_c(at[acc])} | {_fmt_c(at['i'] * 1e-3)} | {s_dc or '-'} | {peak} | {limit} |"
        )
    title = (
        f"Controllers of Turning-v{cfg.version} as linear laws (default condition: {p.cut.rpm:g} rpm"
        f"{', bar mid-span' if rig_for(cfg.version).along_bar else ''}); dotted: the passive compliance peak"
    )
    plot_controller_response(
        f, responses, compliance, out / "response.png", title=title, chatter_hz=f_chat, palette=palette()
    )
    acc_name = rig_for(cfg.version).acceleration
    lines = [
        f"# What each controller does: linear laws on Turning-v{cfg.version}",
        "",
        f"Produced by `{command_line(argv)}`; figure `response.png`.",
        "",
        "Every controller as the linear law it is (the PID, the LQG) or that it is for small signals (a trained "
        "model: its tangent at the steady cut without sensor noise, `agents.linearise`, exact derivatives of the "
        "network through its observation normaliser; a residual model: its base's law plus that tangent, the base's "
        "filter fed the sum sent). Responses are from each sensor to the valve voltage, with "
        "the sample-and-hold, without the rig's latency (the analysis adds it). The linear law says nothing of "
        "saturation or the valve's dead band and hysteresis, which the simulator has; the simulated scores are "
        "in `benchmark.md` and `robustness.md`.",
        "",
        f"Default condition: {p.cut.rpm:g} rpm; passive compliance peak at **{f_chat:.0f} Hz**; passive analytic "
        f"limit b_lim = {b_passive * 1e3:.4g} mm.",
        "",
        f"| controller | law | C from {acc_name} at {f_chat:.0f} Hz [V/(m/s^2)] | C from i at {f_chat:.0f} Hz "
        "[V/mA] | C from stroke at 1 Hz [V/mm] | closed-loop peak D/F [um/N] | b_lim [mm] | gain |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
        f"| passive | valve closed | - | - | - | {float(np.max(np.abs(g_passive))) * 1e6:.3g} at {f_chat:.0f} Hz"
        f" | {b_passive * 1e3:.4g} | 1.00 |",
        *rows,
        "",
    ]
    if skipped:
        lines += ["Not linearised:", "", *[f"- {s}" for s in skipped], ""]
    try:
        atomic_write(out / "response.md", "\n".join(lines))
    except OSError as exc:
        raise CLIError(f"{out / 'response.md'}: {exc.strerror or exc}") from None
    print("\n".join(lines))
    return 0
