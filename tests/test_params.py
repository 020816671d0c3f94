"""Parameter groups: unit metadata, validation messages naming ``group.field``, frozen value semantics."""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

import pytest

import lathe_env
from lathe_env.params import (
    MAX_DELAY_SUBSTEPS,
    BarParams,
    CutParams,
    HydraulicParams,
    MechParams,
    SensorParams,
    SimParams,
    TurningParams,
    ValveParams,
)

GROUPS: dict[str, type[Any]] = {
    "mech": MechParams,
    "valve": ValveParams,
    "hydraulic": HydraulicParams,
    "cut": CutParams,
    "sensor": SensorParams,
    "sim": SimParams,
    "bar": BarParams,
}

#: Fields that may be zero (dampings, the holder-jaw spring, the width of cut, the sensor noise): a list of
#: its own, not read from the metadata, so that a changed range check shows up here.
ZERO_ALLOWED = {
    ("mech", "h_ct"),
    ("mech", "h_w"),
    ("mech", "h_ws"),
    ("mech", "k_w"),
    ("mech", "h_b"),
    ("mech", "h_e"),
    ("cut", "b0"),
    ("sensor", "acc_noise"),
    ("sensor", "current_noise"),
    ("sensor", "stroke_noise"),
    ("sensor", "aa_cutoff_hz"),  # 0: no filter (v0)
    ("hydraulic", "stroke_max"),  # 0: no end stop (v0)
    ("hydraulic", "h_stop"),
    ("mech", "m_w2"),  # 0: no second bar mode (bar.n_modes = 1)
    ("mech", "k_ws2"),
    ("mech", "h_ws2"),
    ("bar", "zeta"),  # 0: an undamped bar (a limit case)
    ("bar", "margin"),  # 0: the tool may reach the supports
    ("cut", "mc"),  # 0: a specific force independent of the chip (the linear law's shape)
    ("cut", "force_sigma"),  # 0: a deterministic force (v0, v1)
    ("cut", "hardness_sigma"),  # 0: a uniform bar
}
#: Fields with a check of their own (fractions of rated current, a whole number that may be 0), tested below.
OWN_CHECK = {
    ("valve", "threshold"),
    ("valve", "hysteresis"),
    ("valve", "null_bias"),
    ("sim", "latency_steps"),
    ("bar", "n_modes"),  # 1 or 2 (tests/test_workpiece.py)
}

ALL_FIELDS = [(g, f.name) for g, cls in GROUPS.items() for f in dataclasses.fields(cls)]
#: Fields that hold names, not quantities (their checks are tested in tests/test_workpiece.py)
NAME_FIELDS = {("bar", "supports"), ("cut", "force_law")}
NUMERIC_FIELDS = [gf for gf in ALL_FIELDS if gf not in NAME_FIELDS]
STRICTLY_POSITIVE = [
    gf for gf in NUMERIC_FIELDS if gf not in ZERO_ALLOWED and gf not in OWN_CHECK and gf != ("sim", "substeps")
]


def make_group(group: str, **changes: Any) -> Any:
    """Construct the parameter group ``group`` with ``changes`` applied to its defaults."""
    return GROUPS[group](**changes)


def field_error(group: str, name: str, text: str) -> str:
    """The regular expression matching ``group.name <text>`` literally."""
    return re.escape(f"{group}.{name} {text}")


# ------------------------------------------------------------------------------------------- metadata
def test_group_list_is_complete() -> None:
    assert [f.name for f in dataclasses.fields(TurningParams)] == [*GROUPS, "version"]
    assert len(ALL_FIELDS) == 16 + 9 + 8 + 12 + 4 + 4 + 8


@pytest.mark.parametrize(("group", "name"), ALL_FIELDS)
@pytest.mark.parametrize("key", ["unit", "source"])
def test_every_field_has_unit_and_source(group: str, name: str, key: str) -> None:
    f = {f.name: f for f in dataclasses.fields(GROUPS[group])}[name]
    value = f.metadata.get(key)
    assert isinstance(value, str), f"{group}.{name} has no {key!r} metadata"
    assert value.strip(), f"{group}.{name} has an empty {key!r}"


@pytest.mark.parametrize(("group", "name"), NUMERIC_FIELDS)
def test_defaults_are_finite_numbers(group: str, name: str) -> None:
    value = getattr(make_group(group), name)
    assert isinstance(value, int | float) and not isinstance(value, bool)
    assert math.isfinite(value)
    assert value > 0 or (group, name) in ZERO_ALLOWED | OWN_CHECK


# ----------------------------------------------------------------------------------------- validation
def test_negative_mass_message_is_exact() -> None:
    with pytest.raises(ValueError, match=re.escape("mech.m_w must be > 0, got -1.0")):
        MechParams(m_w=-1.0)


@pytest.mark.parametrize(("group", "name"), STRICTLY_POSITIVE)
@pytest.mark.parametrize("value", [0.0, -1.0, -1e-12])
def test_non_positive_rejected_where_strictly_positive(group: str, name: str, value: float) -> None:
    with pytest.raises(ValueError, match=field_error(group, name, f"must be > 0, got {value!r}")):
        make_group(group, **{name: value})


@pytest.mark.parametrize(
    ("group", "name"),
    [
        ("mech", "m_ct"),
        ("mech", "m_w"),
        ("mech", "m_b"),
        ("mech", "m_e"),
        ("mech", "k_ct"),
        ("mech", "k_ws"),
        ("mech", "k_b"),
        ("hydraulic", "V0"),
        ("hydraulic", "A_p"),
        ("hydraulic", "beta"),
        ("cut", "k_s"),
    ],
)
def test_masses_stiffnesses_volumes_are_strictly_positive(group: str, name: str) -> None:
    assert (group, name) in STRICTLY_POSITIVE
    with pytest.raises(ValueError, match=field_error(group, name, "must be > 0, got 0.0")):
        make_group(group, **{name: 0.0})


@pytest.mark.parametrize(("group", "name"), sorted(ZERO_ALLOWED))
@pytest.mark.parametrize("value", [-1, -1.0, -1e-300])
def test_negative_rejected_where_zero_allowed(group: str, name: str, value: float) -> None:
    with pytest.raises(ValueError, match=field_error(group, name, f"must be >= 0, got {value!r}")):
        make_group(group, **{name: value})


def test_negative_damping_message_is_exact() -> None:
    with pytest.raises(ValueError, match=re.escape("mech.h_w must be >= 0, got -1")):
        MechParams(h_w=-1)


@pytest.mark.parametrize(("group", "name"), sorted(ZERO_ALLOWED))
def test_zero_allowed_where_check_is_non_negative(group: str, name: str) -> None:
    g = make_group(group, **{name: 0.0})
    assert getattr(g, name) == 0.0
    # and the whole parameter set accepts it
    p = TurningParams(**{group: g})
    assert getattr(getattr(p, group), name) == 0.0


@pytest.mark.parametrize("changes", [{"k_w": 0.0}, {"h_w": 0.0}, {"k_w": 0.0, "h_w": 0.0}])
def test_holder_decoupled_is_allowed(changes: dict[str, float]) -> None:
    p = lathe_env.default_params()
    q = p.replace(mech=p.mech.replace(**changes))
    for name, value in changes.items():
        assert getattr(q.mech, name) == value


def test_zero_width_of_cut_is_allowed() -> None:
    p = TurningParams(cut=CutParams(b0=0.0))
    assert p.cut.b0 == 0.0


@pytest.mark.parametrize("rpm", [0, 0.0, -1.0, -1500.0])
def test_rpm_must_be_positive(rpm: float) -> None:
    with pytest.raises(ValueError, match=field_error("cut", "rpm", f"must be > 0, got {rpm!r}")):
        CutParams(rpm=rpm)


@pytest.mark.parametrize(
    ("group", "name"),
    [
        ("mech", "m_w"),
        ("mech", "h_w"),
        ("mech", "k_w"),
        ("valve", "R"),
        ("valve", "zeta"),
        ("hydraulic", "beta"),
        ("cut", "rpm"),
        ("cut", "b0"),
        ("sensor", "acc_noise"),
        ("sim", "control_hz"),
        ("sim", "substeps"),
        ("sim", "episode_s"),
    ],
)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_rejected(group: str, name: str, value: float) -> None:
    with pytest.raises(ValueError, match=field_error(group, name, f"must be finite, got {value!r}")):
        make_group(group, **{name: value})


@pytest.mark.parametrize(("group", "name"), [("mech", "m_w"), ("cut", "rpm"), ("sim", "substeps")])
@pytest.mark.parametrize("value", ["fast", "1500", None, True, [1.0], 1 + 0j])
def test_non_number_rejected(group: str, name: str, value: Any) -> None:
    with pytest.raises(ValueError, match=field_error(group, name, f"must be a real number, got {value!r}")):
        make_group(group, **{name: value})


@pytest.mark.parametrize("substeps", [2.5, 0, 0.0, -1, 1.5])
def test_substeps_must_be_whole_and_positive(substeps: float) -> None:
    with pytest.raises(
        ValueError, match=field_error("sim", "substeps", f"must be a whole number >= 1, got {substeps!r}")
    ):
        SimParams(substeps=substeps)


@pytest.mark.parametrize("substeps", [1, 2, 2.0, 37])
def test_whole_substeps_accepted(substeps: float) -> None:
    sim = SimParams(substeps=substeps)
    assert sim.substeps == substeps
    assert sim.dt == pytest.approx(1.0 / (sim.control_hz * substeps), rel=1e-15)


@pytest.mark.parametrize(
    ("control_hz", "substeps", "rpm"),
    [(10.0, 1, 1500.0), (50.0, 1, 1600.0), (2000.0, 1, 70000.0), (1000.0, 2, 70000.0)],
)
def test_substep_too_coarse_for_delay(control_hz: float, substeps: int, rpm: float) -> None:
    sim = SimParams(control_hz=control_hz, substeps=substeps)
    cut = CutParams(rpm=rpm)
    assert cut.tau / sim.dt < 2.0  # the premise: the delay spans less than two sub-steps
    with pytest.raises(ValueError, match=re.escape("sim.substeps")):
        TurningParams(sim=sim, cut=cut)


@pytest.mark.parametrize(("control_hz", "substeps", "rpm"), [(50.0, 1, 1400.0), (2000.0, 1, 50000.0)])
def test_delay_of_two_or_more_substeps_accepted(control_hz: float, substeps: int, rpm: float) -> None:
    p = TurningParams(sim=SimParams(control_hz=control_hz, substeps=substeps), cut=CutParams(rpm=rpm))
    assert p.cut.tau / p.sim.dt >= 2.0


def test_coarse_substep_rejected_by_replace() -> None:
    p = lathe_env.default_params()
    with pytest.raises(ValueError, match=re.escape("sim.substeps")):
        p.replace(sim=SimParams(control_hz=10.0, substeps=1))


@pytest.mark.parametrize("rpm", [0.05, 0.01, 1e-6])
def test_rpm_too_low_for_delay_buffer(rpm: float) -> None:
    p = lathe_env.default_params()
    assert p.cut.replace(rpm=rpm).tau / p.sim.dt > MAX_DELAY_SUBSTEPS
    with pytest.raises(ValueError, match=re.escape(f"cut.rpm = {rpm!r}")):
        p.replace(cut=p.cut.replace(rpm=rpm))


def test_rpm_just_inside_delay_buffer_accepted() -> None:
    p = lathe_env.default_params()
    rpm = 1.01 * 60.0 / (MAX_DELAY_SUBSTEPS * p.sim.dt)
    q = p.replace(cut=p.cut.replace(rpm=rpm))  # only the parameters: no env (that would allocate the buffer)
    assert q.cut.tau / q.sim.dt <= MAX_DELAY_SUBSTEPS


@pytest.mark.parametrize("group", list(GROUPS))
@pytest.mark.parametrize("value", ["x", 1.0, None])
def test_turning_params_rejects_wrong_group_type(group: str, value: Any) -> None:
    with pytest.raises(ValueError, match=re.escape(f"{group} must be a {GROUPS[group].__name__}")):
        TurningParams(**{group: value})


def test_turning_params_mech_string_names_mech() -> None:
    with pytest.raises(ValueError, match=re.escape("mech")):
        lathe_env.TurningParams(mech="x")  # type: ignore[arg-type]


def test_swapped_groups_rejected() -> None:
    with pytest.raises(ValueError, match=re.escape("sim must be a SimParams, got MechParams")):
        TurningParams(sim=MechParams())  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------- value semantics
@pytest.mark.parametrize("group", list(GROUPS))
def test_turning_params_is_frozen(group: str) -> None:
    p = lathe_env.default_params()
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(p, group, make_group(group))


@pytest.mark.parametrize(("group", "name"), ALL_FIELDS)
def test_groups_are_frozen(group: str, name: str) -> None:
    g = make_group(group)
    before = getattr(g, name)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(g, name, 1.0)
    assert getattr(g, name) == before


def test_hashable_and_equal_by_value() -> None:
    p, q = lathe_env.default_params(), TurningParams()
    assert p == q
    assert p is not q
    assert hash(p) == hash(q)
    r = p.replace(cut=p.cut.replace(rpm=1800.0))
    assert r != p
    table = {p: "default", r: "fast"}
    assert len(table) == 2
    assert table[q] == "default"
    assert table[TurningParams(cut=CutParams(rpm=1800.0))] == "fast"


@pytest.mark.parametrize("group", list(GROUPS))
def test_groups_hashable(group: str) -> None:
    assert hash(make_group(group)) == hash(make_group(group))
    assert len({make_group(group), make_group(group)}) == 1


def test_default_params_equals_constructor() -> None:
    assert lathe_env.default_params() == TurningParams()
    assert lathe_env.default_params() == TurningParams(
        mech=MechParams(),
        valve=ValveParams(),
        hydraulic=HydraulicParams(),
        cut=CutParams(),
        sensor=SensorParams(),
        sim=SimParams(),
    )


@pytest.mark.parametrize(
    ("group", "name", "value"),
    [
        ("mech", "m_w", 5.0),
        ("valve", "u_max", 5.0),
        ("hydraulic", "V0", 3e-5),
        ("cut", "rpm", 1800.0),
        ("cut", "b0", 0.0),
        ("sensor", "acc_noise", 0.0),
        ("sim", "substeps", 20),
    ],
)
def test_replace_on_group_and_whole(group: str, name: str, value: float) -> None:
    p = lathe_env.default_params()
    old_group = getattr(p, group)
    new_group = old_group.replace(**{name: value})
    assert type(new_group) is type(old_group)
    assert getattr(new_group, name) == value
    assert getattr(old_group, name) != value  # the original is untouched
    for f in dataclasses.fields(old_group):
        if f.name != name:
            assert getattr(new_group, f.name) == getattr(old_group, f.name)
    q = p.replace(**{group: new_group})
    assert getattr(getattr(q, group), name) == value
    for other in GROUPS:
        if other != group:
            assert getattr(q, other) == getattr(p, other)
    assert p == TurningParams()
    assert dataclasses.replace(p, **{group: new_group}) == q


@pytest.mark.parametrize(
    ("group", "name", "value", "text"),
    [
        ("mech", "m_w", -1.0, "must be > 0, got -1.0"),
        ("cut", "rpm", math.nan, "must be finite, got nan"),
        ("sim", "substeps", 2.5, "must be a whole number >= 1, got 2.5"),
    ],
)
def test_replace_validates_again(group: str, name: str, value: float, text: str) -> None:
    g = make_group(group)
    with pytest.raises(ValueError, match=field_error(group, name, text)):
        g.replace(**{name: value})
    with pytest.raises(ValueError, match=field_error(group, name, text)):
        dataclasses.replace(g, **{name: value})


def test_replace_whole_rejects_wrong_type() -> None:
    with pytest.raises(ValueError, match=re.escape("cut must be a CutParams")):
        lathe_env.default_params().replace(cut="x")


# ------------------------------------------------------------------------------------- derived values
@pytest.mark.parametrize("rpm", [1.0, 1200.0, 1500.0, 1800.0, 2000.0, 12345.6])
def test_tau_is_spindle_period(rpm: float) -> None:
    assert CutParams(rpm=rpm).tau == pytest.approx(60.0 / rpm, rel=1e-15)


def test_default_tau() -> None:
    assert TurningParams().cut.tau == pytest.approx(0.04, rel=1e-15)


@pytest.mark.parametrize(("beta", "A_p", "V0"), [(1.4e9, 5.5e-4, 2.0e-5), (1.2e9, 1e-3, 5e-5), (2e9, 3e-4, 1e-6)])
def test_hydraulic_stiffness(beta: float, A_p: float, V0: float) -> None:
    hy = HydraulicParams(beta=beta, A_p=A_p, V0=V0)
    assert hy.k_h == pytest.approx(4.0 * beta * A_p**2 / V0, rel=1e-14)


def test_default_hydraulic_stiffness() -> None:
    assert HydraulicParams().k_h == pytest.approx(8.47e7, rel=1e-3)


@pytest.mark.parametrize(("control_hz", "substeps"), [(2000.0, 10), (1000.0, 1), (5000.0, 7), (2000.0, 20)])
def test_sim_rates(control_hz: float, substeps: int) -> None:
    sim = SimParams(control_hz=control_hz, substeps=substeps)
    assert sim.dt == pytest.approx(1.0 / (control_hz * substeps), rel=1e-15)
    assert sim.dt_control == pytest.approx(1.0 / control_hz, rel=1e-15)
    assert sim.dt * substeps == pytest.approx(sim.dt_control, rel=1e-14)


@pytest.mark.parametrize(
    ("episode_s", "control_hz", "expected"),
    [(0.5, 2000.0, 1000), (0.01, 2000.0, 20), (1.0, 1000.0, 1000), (1e-6, 2000.0, 1), (0.0123, 2000.0, 25)],
)
def test_max_steps(episode_s: float, control_hz: float, expected: int) -> None:
    sim = SimParams(episode_s=episode_s, control_hz=control_hz)
    assert sim.max_steps == expected
    assert isinstance(sim.max_steps, int)


def test_default_sim() -> None:
    sim = TurningParams().sim
    assert sim.max_steps == 2000
    assert sim.dt == pytest.approx(5e-5, rel=1e-15)


@pytest.mark.parametrize(
    ("group", "field", "value"),
    [("mech", "m_w", 1e-100), ("mech", "m_e", 1e9), ("mech", "k_ws", 1e-3), ("mech", "k_ct", 1e20),
     ("mech", "h_w", 1e12)],
)  # fmt: skip
def test_values_decades_from_a_lathe_rejected_by_name(group: str, field: str, value: float) -> None:
    # a workpiece of 1e-100 kg made NaN observations for a whole episode: now a one-line error naming the field
    p = lathe_env.default_params()
    with pytest.raises(ValueError, match=rf"{group}\.{field} = .* outside the range"):
        p.replace(**{group: getattr(p, group).replace(**{field: value})})


def test_an_absent_spring_or_damper_stays_allowed() -> None:
    p = lathe_env.default_params()
    q = p.replace(mech=p.mech.replace(k_w=0.0, h_w=0.0, h_e=0.0))
    assert q.mech.k_w == 0.0


def test_an_episode_longer_than_memory_allows_rejected() -> None:
    p = lathe_env.default_params()
    with pytest.raises(ValueError, match=r"sim\.episode_s = 10000000.0 s .* more than the 2000000"):
        p.replace(sim=p.sim.replace(episode_s=1e7))
    assert p.replace(sim=p.sim.replace(episode_s=1000.0)).sim.max_steps == 2_000_000


def test_a_width_of_cut_that_overflows_the_maps_rejected() -> None:
    # b0 has no natural upper bound, but b0 k_s overflowing makes the exact maps infinite: refused, not NaN
    p = lathe_env.default_params()
    q = p.replace(cut=p.cut.replace(b0=1e300))
    with pytest.raises(ValueError, match="map of these parameters is not finite"):
        lathe_env.TurningEnv(q)


# ------------------------------------------------------------------------------ rig versions (Turning-v1)
@pytest.mark.parametrize("name", ["threshold", "hysteresis"])
@pytest.mark.parametrize("value", [-0.01, 1.0, 2.0])
def test_valve_fractions_are_checked(name: str, value: float) -> None:
    with pytest.raises(ValueError, match=re.escape(f"valve.{name} must be a fraction of rated current in [0, 1)")):
        ValveParams(**{name: value})


@pytest.mark.parametrize("value", [-1.0, 1.0, 5.0])
def test_null_bias_is_a_signed_fraction(value: float) -> None:
    with pytest.raises(ValueError, match=re.escape("valve.null_bias must be a fraction of rated current in (-1, 1)")):
        ValveParams(null_bias=value)
    assert ValveParams(null_bias=-0.02).null_bias == -0.02


@pytest.mark.parametrize("value", [-1, 0.5])
def test_latency_is_a_whole_number(value: float) -> None:
    with pytest.raises(ValueError, match=re.escape("sim.latency_steps must be a whole number >= 0")):
        SimParams(latency_steps=value)
    assert SimParams(latency_steps=0).latency_steps == 0


@pytest.mark.parametrize(
    ("group", "changes"),
    [
        ("valve", {"threshold": 0.002}),
        ("valve", {"hysteresis": 0.02}),
        ("valve", {"null_bias": 0.01}),
        ("hydraulic", {"stroke_max": 0.01}),
        ("sensor", {"aa_cutoff_hz": 500.0}),
    ],
)
def test_v0_refuses_what_only_v1_models(group: str, changes: dict[str, float]) -> None:
    """The ideal rig does not model the nonidealities: setting one there is an error, never silently ignored."""
    p = lathe_env.default_params(version=0)
    name = next(iter(changes))
    with pytest.raises(ValueError, match=re.escape(f"{group}.{name} is modelled by the realistic rig only")):
        p.replace(**{group: getattr(p, group).replace(**changes)})
    # ... and v1 takes it
    p1 = lathe_env.default_params(version=1)
    p1.replace(**{group: getattr(p1, group).replace(**changes)})


def test_v1_defaults_and_their_passive_machine() -> None:
    p0, p1 = lathe_env.default_params(0), lathe_env.default_params(1)
    assert (p0.version, p1.version) == (0, 1)
    assert p0 == TurningParams()
    # the passive machine is v0's: masses, cut, oil column
    assert p1.mech == p0.mech and p1.cut == p0.cut
    assert p1.hydraulic.k_h == p0.hydraulic.k_h
    # the action range maps to the rated current at DC
    assert p1.valve.u_max == pytest.approx(p1.valve.R * p1.valve.i_max)
    # a low-flow valve: 0.108 L/min at no load
    assert p1.hydraulic.K_q * 60e3 == pytest.approx(0.108)
    assert p1.sim.latency_steps == 1


@pytest.mark.parametrize("version", [3, -1, True, "1"])
def test_unknown_version_is_refused(version: Any) -> None:
    with pytest.raises(ValueError, match="version must be one of"):
        TurningParams(version=version)
    with pytest.raises(ValueError, match="version must be one of"):
        lathe_env.default_params(version=version)


def test_v1_needs_stops_inside_the_cylinder() -> None:
    p1 = lathe_env.default_params(1)
    with pytest.raises(ValueError, match=re.escape("hydraulic.stroke_max must be > 0 on version 1")):
        p1.replace(hydraulic=p1.hydraulic.replace(stroke_max=0.0))
    with pytest.raises(ValueError, match=re.escape("must be below the oil column's length")):
        p1.replace(hydraulic=p1.hydraulic.replace(stroke_max=0.02))
