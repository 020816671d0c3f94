"""Every figure of the project, drawn with matplotlib on Agg canvases (no pyplot state; install the ``plot`` extra).

The library, the agents and the command line all draw here, so one look is kept: :func:`new_figure` makes a
figure, :func:`save_png` writes it atomically (a reader never sees half a PNG). The figures take results, not
policies: the measures they show (envelope, RMS) come from :mod:`lathe_env.evaluation.metrics`, the same
estimators as the tables. They know no policy by name: fixed colours and legend names (the baselines' of
:mod:`agents.baselines.registry`, which the command line passes) come in as ``palette`` and ``legend``.

One module per job: :mod:`~lathe_env.figures.canvas` (figure, PNG, colours), :mod:`~lathe_env.figures.benchmark`,
:mod:`~lathe_env.figures.lobes`, :mod:`~lathe_env.figures.training`, :mod:`~lathe_env.figures.bar`,
:mod:`~lathe_env.figures.response`; every function is importable from :mod:`lathe_env.figures` itself.

* :func:`plot_fig8`: the paper's Fig. 8 (vibration, actuator force, cutting force over time) for any traces;
* :func:`plot_bars`: the benchmark's means per policy with their spread;
* :func:`plot_passive_lobes`: the passive lobe diagram with the lobe numbers and the random-condition box;
* :func:`plot_controller_lobes`: passive and controlled analytic lobes, optionally a simulated stability map;
* :func:`plot_valve_sweep`: the stability gain of the PID against the servovalve bandwidth;
* :func:`plot_learning_curve`: the held-out evaluations of a training run;
* :func:`plot_bar_map`: the analytic limit over (position along the bar x speed), passive and controlled;
* :func:`plot_bar_pass`: simulated passes along the bar, their chattering stretches and the analytic limit;
* :func:`plot_controller_response`: linear (or linearised) controllers' frequency responses and the compliance of
  the loop each closes.
"""

from lathe_env.figures.bar import plot_bar_map, plot_bar_pass
from lathe_env.figures.benchmark import Trace, fig8_label, plot_bars, plot_fig8
from lathe_env.figures.canvas import DPI, legend_name, new_figure, policy_colors, save_png
from lathe_env.figures.lobes import plot_controller_lobes, plot_passive_lobes, plot_valve_sweep
from lathe_env.figures.response import plot_controller_response
from lathe_env.figures.training import plot_learning_curve

__all__ = [
    "DPI",
    "Trace",
    "fig8_label",
    "legend_name",
    "new_figure",
    "plot_bar_map",
    "plot_bar_pass",
    "plot_bars",
    "plot_controller_lobes",
    "plot_controller_response",
    "plot_fig8",
    "plot_learning_curve",
    "plot_passive_lobes",
    "plot_valve_sweep",
    "policy_colors",
    "save_png",
]
