"""The columns of the physics core's per-control-step output: the kernel's own, then the plant's probes and its
limit flags (:func:`out_columns`); :class:`OUT` names those every rig reports (:data:`COMMON_COLUMNS`)."""

from __future__ import annotations

from lathe_env.params import TurningParams
from lathe_env.plant import kernel
from lathe_env.plant.rules import END_STOP_FLAG, Plant

__all__ = ["COMMON_COLUMNS", "COMMON_FLAGS", "COMMON_PROBES", "OUT", "out_columns"]


def out_columns(plant: Plant, params: TurningParams) -> tuple[str, ...]:
    """Names of the columns of :meth:`TurningCore.step`'s output: the kernel's base columns, the plant's probes,
    its limit flags."""
    return tuple(kernel.BASE_COLUMNS._fields) + plant.probes + plant.limit_names(params)


#: The plant probes and limit flags every rig's plant reports, in this order after the kernel's base columns:
#: the output layout :class:`OUT` names, the same for every rig (:mod:`lathe_env.plant.rigs` checks each
#: registered plant against it). A rig with more signals appends them after these.
COMMON_PROBES = ("a_w", "F_ext", "a_meas", "stroke")
#: ... and the limit flags every rig's plant reports, after its probes.
COMMON_FLAGS = ("spool_saturated", "pressure_saturated", END_STOP_FLAG)
#: The names of the columns of :class:`OUT`, in order.
COMMON_COLUMNS = (*kernel.BASE_COLUMNS._fields, *COMMON_PROBES, *COMMON_FLAGS)


class OUT:
    """Columns of the per-control-step output of :meth:`TurningCore.step`, the same for every rig (values at the
    end of the step unless said otherwise; :data:`COMMON_COLUMNS`); ``out[:, OUT.D]`` is the column of all envs.
    Code that reads a rig's own signals finds them by name (:func:`out_columns`)."""

    D = kernel.BASE_COLUMNS.d  #: relative displacement d = x_w - x_ct [m]
    F_MP = kernel.BASE_COLUMNS.F_mp  #: cutting force [N]
    MSV = kernel.BASE_COLUMNS.msv  #: mean over the sub-steps of (d - d_eq)^2 [m^2]
    IN_CUT = kernel.BASE_COLUMNS.in_cut  #: 1.0 if the tool is in the cut
    CUT_FRACTION = kernel.BASE_COLUMNS.cut_fraction  #: fraction of the sub-steps in cut
    MAX_ABS_V = kernel.BASE_COLUMNS.max_abs_v  #: max over the sub-steps of |d - d_eq| [m]
    S = kernel.BASE_COLUMNS.s  #: surface just cut s(t) [m]
    ACC_W = COMMON_COLUMNS.index("a_w")  #: workpiece acceleration x_w'' [m/s^2]
    F_EXT = COMMON_COLUMNS.index("F_ext")  #: actuator force A_p P_L [N]
    ACC_MEAS = COMMON_COLUMNS.index("a_meas")  #: what the accelerometer reads [m/s^2]
    STROKE = COMMON_COLUMNS.index("stroke")  #: eliminator stroke x_e - x_b [m]
    SPOOL_SAT = COMMON_COLUMNS.index("spool_saturated")  #: 1.0 if the spool hit its stop in any sub-step
    PRESSURE_SAT = COMMON_COLUMNS.index("pressure_saturated")  #: 1.0 if the relief valve limited P_L in a sub-step
    AT_END_STOP = COMMON_COLUMNS.index(END_STOP_FLAG)  #: 1.0 if the eliminator was on a cylinder end stop (v1)
    N = len(COMMON_COLUMNS)
