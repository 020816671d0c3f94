"""What a sweep reports: the log line of each trial (:func:`_trial_line`), the best trial (:func:`_best`), and the
result files (:func:`_write_results`: best hyperparameters or gains, trials CSV, plots)."""

from __future__ import annotations

import csv
import io
import sys
import warnings
from pathlib import Path
from typing import Any

from agents.sweep.config import SweepConfig
from agents.sweep.space import pid_gains_from, rl_hyperparams


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _trial_line(t: Any, best: tuple[float, int] | None, worker: str) -> str:
    state = t.state.name
    value = f" value {t.value:.5g}" if t.value is not None else ""
    took = f" {t.duration.total_seconds():.1f} s" if t.duration is not None else ""
    best_s = f" best {best[0]:.5g} (#{best[1]})" if best is not None else ""
    retry = f" retry of #{t.system_attrs['failed_trial']}" if "failed_trial" in t.system_attrs else ""
    base = " baseline" if t.user_attrs.get("baseline") else ""
    params = " ".join(f"{k}={_fmt(v)}" for k, v in t.params.items())
    return f"trial {t.number} {state}{value}{took}{best_s}{retry}{base} [{worker}] {params}".rstrip()


def _best(study: Any) -> Any:
    from optuna.trial import TrialState  # heavy optional dependency: imported when used

    done = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)) if t.value is not None]
    return min(done, key=lambda t: (t.value, t.number)) if done else None


def _plots(study: Any, out: Path, name: str) -> list[Path]:
    # heavy optional dependencies: imported when used
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.trial import TrialState
    from optuna.visualization import matplotlib as ovm

    from lathe_env.figures import DPI, save_png  # lathe_env loads numba and gymnasium: imported when used

    written = []
    # fANOVA's importances from a handful of trials are a guess: the title says how many it had
    n_done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    plots = (
        ("history", ovm.plot_optimization_history, "optimisation history (lower is better)"),
        ("importances", ovm.plot_param_importances, f"parameter importances (fANOVA, {n_done} trials)"),
    )
    for suffix, plot, title in plots:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # optuna.visualization.matplotlib is experimental
            try:
                ax = plot(study)
            except (ValueError, RuntimeError, ZeroDivisionError) as exc:  # too few trials, constant parameters
                print(f"no {suffix} plot yet: {exc}", file=sys.stderr)
                continue
        fig: Any = ax.figure
        for loc in ("left", "right"):
            ax.set_title("", loc=loc)  # Optuna's own titles
        ax.set_title(f"{name}: {title}", fontsize=10)
        path = out / f"{name}_{suffix}.png"
        fig.set_dpi(DPI)  # save_png writes at the figure's resolution (pyplot's default is 100 dpi)
        save_png(fig, path)
        plt.close(fig)
        written.append(path)
    return written


def _trials_csv(study: Any, path: Path) -> None:
    from lathe_env.atomic import atomic_write  # lathe_env loads numba and gymnasium: imported when used

    trials = study.get_trials(deepcopy=False)
    names = list(dict.fromkeys(k for t in trials for k in t.params))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["number", "state", "value", "duration_s", "retry_of", "baseline", "not_needed", "worker", *names])
    for t in trials:
        w.writerow(
            [
                t.number,
                t.state.name,
                "" if t.value is None else repr(t.value),
                "" if t.duration is None else round(t.duration.total_seconds(), 3),
                t.system_attrs.get("failed_trial", ""),
                int(bool(t.user_attrs.get("baseline"))),
                int(bool(t.user_attrs.get("not_needed"))),
                t.user_attrs.get("worker", ""),
                *(repr(t.params[n]) if n in t.params else "" for n in names),
            ]
        )
    text = buf.getvalue()
    atomic_write(path, text)


def _write_results(
    study: Any, cfg: SweepConfig, name: str, base: dict[str, Any] | None, shown_url: str, command: str
) -> tuple[list[Path], Any, float | None]:
    from lathe_env.atomic import atomic_write  # lathe_env loads numba and gymnasium: imported when used

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    best = _best(study)
    baseline = next(
        (t for t in study.get_trials(deepcopy=False) if t.user_attrs.get("baseline") and t.value is not None), None
    )
    baseline_value = None if baseline is None else float(baseline.value)
    _trials_csv(study, out / f"{name}.csv")
    files.append(out / f"{name}.csv")
    if best is None:
        return files, None, baseline_value
    record = {
        "study": name,
        "storage": shown_url,
        "trial": best.number,
        "value": float(best.value),
        "baseline_value": baseline_value,
        "finished_trials": sum(t.state.name in ("COMPLETE", "PRUNED") for t in study.get_trials(deepcopy=False)),
        "seed": cfg.seed,
        "command": command,
    }
    if cfg.algo.lower() == "pid":
        gains = pid_gains_from(best.params)
        extra = {
            "objective": "agents.pid.tune's, negated: -(min(G, 2.5) + 0.5 mean_k min(r_k, 2.5)); lower is better",
            **record,
            "params": dict(best.params),
            "n_conditions": cfg.n_conditions,
        }
        path = out / f"{name}_best.json"
        gains.save(path, extra)
        files.append(path)
        if cfg.gains_out:
            gains.save(cfg.gains_out, extra)
            files.append(Path(cfg.gains_out))
    else:
        assert base is not None
        hp = rl_hyperparams(base, best.params)
        header = "".join(
            f"# {line}\n"
            for line in (
                f"Best trial of the Optuna study {name!r} ({shown_url}): trial {best.number}, held-out score "
                f"{best.value:.5g} (baseline {baseline_value if baseline_value is None else f'{baseline_value:.5g}'}"
                f"; lower is better), {cfg.timesteps} training steps per trial.",
                f"Sampled: {', '.join(f'{k}={_fmt(v)}' for k, v in best.params.items())}.",
                f"Produced by `{command}`; n_timesteps is the base file's full budget.",
                f"Train with: python train.py train --algo {cfg.algo.lower()} --env {cfg.env} --conf-file THIS_FILE",
            )
        )
        import yaml  # the sb3 extra (pyyaml): imported when used

        text = header + yaml.safe_dump({cfg.env: hp}, sort_keys=False, default_flow_style=None)
        path = out / f"{name}_best.yml"
        atomic_write(path, text)
        files.append(path)
    try:
        files += _plots(study, out, name)
    except ImportError as exc:
        print(f"no plots (matplotlib missing: {exc})", file=sys.stderr)
    return files, best, baseline_value
