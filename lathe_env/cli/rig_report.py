"""``python train.py rig-report``: what the cascade PID puts on the realistic rig's hardware (voltage, coil
current, spool, pressure, stroke as fractions of their ranges), its stroke over a long cut against a null bias,
its analytic stability gain, and what each of the rig's nonidealities costs it alone (``OUT/rig_report.md``)."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lathe_env.atomic import atomic_write
from lathe_env.cli.common import CLIError, command_line, require_pid
from lathe_env.evaluation import metrics, run_lockstep
from lathe_env.evaluation.levels import hardware_levels
from lathe_env.params import TurningParams, default_params


@dataclass
class RigReportArgs:
    """The cascade PID on the realistic rig: hardware levels, stroke against a null bias, stability gain, and the
    cost of each nonideality alone (default condition, from tool entry)."""

    out: str = "results/v1"
    """output folder: rig_report.md"""
    seconds: float = 1.0
    """episode length of the level and ablation runs [s]; the RMS is over its second half (steady state)"""
    bias_seconds: float = 10.0
    """episode length of the null-bias runs [s]"""
    bias: float = 0.02
    """null bias of those runs, fraction of rated current (the catalogue's bound: 2 %)"""


#: Levels below this fraction of their range are written 0: with zero gains the valve's signals are rounding
#: (1e-17 to 1e-15 of the range, different on another CPU), not a level.
_ROUNDING = 1e-12


def _pct(fraction: float) -> float:
    """``fraction`` of a range in percent, 0 below :data:`_ROUNDING`."""
    return 0.0 if abs(fraction) < _ROUNDING else 100.0 * fraction


def ablations(p: TurningParams) -> list[tuple[str, TurningParams]]:
    """The rig with every nonideality off (the ideal valve, no latency, a transparent sensor filter), then with
    one at a time at its v1 default, then all (``p`` itself)."""
    ideal = p.replace(
        valve=p.valve.replace(threshold=0.0, hysteresis=0.0, null_bias=0.0),
        sensor=p.sensor.replace(aa_cutoff_hz=1e5),  # 0.1 deg at the chatter frequency: no filter
        sim=p.sim.replace(latency_steps=0),
    )
    return [
        ("none (ideal valve, no latency, no filter)", ideal),
        (
            f"threshold {p.valve.threshold * 100:g} % only",
            ideal.replace(valve=ideal.valve.replace(threshold=p.valve.threshold)),
        ),
        (
            f"hysteresis {p.valve.hysteresis * 100:g} % only",
            ideal.replace(valve=ideal.valve.replace(hysteresis=p.valve.hysteresis)),
        ),
        ("null bias 2 % only", ideal.replace(valve=ideal.valve.replace(null_bias=0.02))),
        (
            f"anti-aliasing filter {p.sensor.aa_cutoff_hz:g} Hz only",
            ideal.replace(sensor=ideal.sensor.replace(aa_cutoff_hz=p.sensor.aa_cutoff_hz)),
        ),
        (
            f"latency {p.sim.latency_steps} period only",
            ideal.replace(sim=ideal.sim.replace(latency_steps=p.sim.latency_steps)),
        ),
        ("all (Turning-v1 default)", p),
    ]


def _run(mod: Any, p: TurningParams, gains: Any = None) -> dict[str, Any]:
    rec = run_lockstep(mod.CascadePID(p, gains), [p], [0])
    return {k: v[:, 0] if v.ndim == 2 else v for k, v in rec.items()}


def run(cfg: RigReportArgs, argv: Sequence[str]) -> int:
    """The report (module docstring), printed and written to ``OUT/rig_report.md``."""
    mod = require_pid("rig-report")
    for name in ("seconds", "bias_seconds"):
        val = getattr(cfg, name)
        if not (math.isfinite(val) and 0 < val <= 100):
            raise CLIError(f"--{name.replace('_', '-')} must be in (0, 100] s, got {val}")
    if not -0.5 < cfg.bias < 0.5:
        raise CLIError(f"--bias must be a fraction of rated current in (-0.5, 0.5), got {cfg.bias}")
    t0 = time.perf_counter()
    base = default_params(1)
    p = base.replace(sim=base.sim.replace(episode_s=cfg.seconds))
    n = round(cfg.seconds * p.sim.control_hz)
    half = slice(n // 2, None)
    passive_gains = mod.PIDGains(kp_a=0.0, kp_i=0.0)
    md = [
        "# The cascade PID on the realistic rig (Turning-v1)",
        "",
        f"Produced by `{command_line(argv)}`. Default condition ({p.cut.rpm:.0f} rpm, b0 = {p.cut.b0 * 1e3:.4f} mm), "
        f"tool entry at t = 0, seed 0, {cfg.seconds:g} s. Vibration RMS over the second half (steady state); the "
        "signals' RMS over the whole episode (the entry transient included) / over the second half, and their peak.",
        "",
        "## Hardware levels (fractions of the rig's ranges)",
        "",
        "| rig | policy | vibration RMS [um] | u RMS whole / 2nd half / peak [% u_max] "
        "| i RMS whole / 2nd half / peak [% i_max] | spool RMS whole / 2nd half / peak [%] | P_L peak [% P_s] "
        "| stroke peak [mm] |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for version in (1, 0):
        q = default_params(version)
        q = q.replace(sim=q.sim.replace(episode_s=cfg.seconds))
        for label, gains in (("pid", None), ("passive", passive_gains)):
            rec = _run(mod, q, gains)
            lv = hardware_levels(rec, q, half)
            whole = hardware_levels(rec, q)

            def cell(key: str, lv: dict[str, float] = lv, whole: dict[str, float] = whole) -> str:
                vals = (whole[key + "_rms"], lv[key + "_rms"], lv[key + "_peak"])
                return " / ".join(f"{_pct(v):.3g}" for v in vals)

            md.append(
                f"| v{version} | {label} | {metrics.rms(rec['vibration'][half]) * 1e6:.3g} | {cell('u')} | "
                f"{cell('i')} | {cell('x_v')} | {lv['P_L_peak'] * 100:.3g} | {lv['stroke_peak_m'] * 1e3:.3g} |"
            )
    md += [
        "",
        f"## Stroke over {cfg.bias_seconds:g} s with a null bias (half stroke {base.hydraulic.stroke_max * 1e3:g} mm)",
        "",
        "| null bias | stroke-centring loop | stroke peak [mm] | on an end stop [% of steps] "
        "| vibration RMS, 2nd half [um] |",
        "|---:|---|---:|---:|---:|",
    ]
    pid_gains = mod.default_gains(1)
    for bias in (cfg.bias, -cfg.bias):
        q = base.replace(valve=base.valve.replace(null_bias=bias), sim=base.sim.replace(episode_s=cfg.bias_seconds))
        nb = round(cfg.bias_seconds * q.sim.control_hz)
        for label, gains in (("on", pid_gains), ("off (kp_s = 0)", dataclasses.replace(pid_gains, kp_s=0.0))):
            rec = _run(mod, q, gains)
            lv = hardware_levels(rec, q)
            md.append(
                f"| {bias * 100:+g} % | {label} | {lv['stroke_peak_m'] * 1e3:.3g} | {lv['end_stop_frac'] * 100:.3g} | "
                f"{metrics.rms(rec['vibration'][nb // 2 :]) * 1e6:.3g} |"
            )
    gain_v1 = mod.stability_gain(pid_gains, base)
    gain_v0 = mod.stability_gain(mod.default_gains(0), default_params(0))
    md += [
        "",
        "## Analytic stability gain (min over 1200-2000 rpm of b_lim with the PID / the passive minimum)",
        "",
        f"- v1 PID on the v1 rig, with its {base.sim.latency_steps} period of latency and the "
        f"{base.sensor.aa_cutoff_hz:g} Hz filter (the valve's linear part: threshold, hysteresis and bias are "
        f"nonlinear, see the table below): **{gain_v1:.3f}**",
        f"- v0 PID on the v0 rig (ideal): {gain_v0:.3f}",
        "",
        "## What each nonideality costs the PID alone (vibration RMS, second half)",
        "",
        "| nonideality on | vibration RMS [um] | i RMS [% i_max] | vs none |",
        "|---|---:|---:|---:|",
    ]
    rows = []
    for label, q in ablations(p):
        rec = _run(mod, q)
        rms = metrics.rms(rec["vibration"][half]) * 1e6
        rows.append((label, rms, hardware_levels(rec, q, half)["i_rms"]))
    ref = rows[0][1]
    for label, rms, i_rms in rows:
        md.append(f"| {label} | {rms:.3g} | {i_rms * 100:.3g} | {rms / ref:.3g} x |")
    rec = _run(mod, p, passive_gains)
    md += ["", f"Passive holder at the same condition: {metrics.rms(rec['vibration'][half]) * 1e6:.3g} um RMS.", ""]
    text = "\n".join(md)
    out = Path(cfg.out) / "rig_report.md"
    atomic_write(out, text)
    print(text)
    print(f"wrote {out} ({time.perf_counter() - t0:.1f} s)")
    return 0
