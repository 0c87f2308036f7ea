"""The control laws against hand-derived cases and their energy-flow meaning (paper §3.2, §4)."""

import math

import numpy as np
import pytest
import scipy.signal

from efclab.backend import NUMPY
from efclab.control import STRATEGY_NAMES, make_strategy
from efclab.control.strategies import (
    AccelerationDrivenDamper,
    EnergyFlowControl,
    Passive,
    PowerDrivenDamper,
    Skyhook,
    SkyhookAdd,
)
from efclab.errors import InputError
from efclab.models.damper.base import Demand, Measurement
from efclab.models.damper.ideal_damper import damping_for_demand, damping_for_force, damping_for_level

CARBODY_MASS_KG = 20.0e3
SECONDARY_STIFFNESS_N_PER_M = 3.8e5
MINIMUM_DAMPING_NS_PER_M = 1.0e4
MAXIMUM_DAMPING_NS_PER_M = 1.2e5


def random_measurements(rng, count):
    return [
        Measurement(
            carbody_acceleration=float(rng.normal(0.0, 0.5)),
            carbody_velocity=float(rng.normal(0.0, 0.05)),
            deflection=float(rng.normal(0.0, 0.01)),
            deflection_rate=float(rng.normal(0.0, 0.05)),
        )
        for _ in range(count)
    ]


def value_of(strategy, measurement, state=None):
    output = strategy.step(NUMPY, strategy.initial_state() if state is None else state, measurement)
    return float(output.value)


def test_names_demands_and_passive_levels():
    strategies = {name: make_strategy(name) for name in STRATEGY_NAMES}
    assert {name: strategy.name for name, strategy in strategies.items()} == {name: name for name in STRATEGY_NAMES}
    assert [strategies[name].demand for name in STRATEGY_NAMES] == [
        Demand.LEVEL,
        Demand.LEVEL,
        Demand.LEVEL,
        Demand.LEVEL,
        Demand.FORCE,
        Demand.LEVEL,
        Demand.FORCE,
    ]
    measurement = Measurement(0.3, -0.02, 0.004, 0.01)
    assert value_of(strategies["soft"], measurement) == 0.3
    assert value_of(strategies["hard"], measurement) == 0.7
    assert Passive("hard").level == 0.7 and Passive(0.5).name == "passive"


def test_skyhook_is_hard_exactly_when_the_damper_does_negative_work_on_the_carbody():
    rng = np.random.default_rng(1)
    skyhook = Skyhook()
    for measurement in random_measurements(rng, 300):
        level = value_of(skyhook, measurement)
        assert level == (1.0 if measurement.carbody_velocity * measurement.deflection_rate > 0 else 0.0)
        # Eq. 13 with H_c,d = 0: among {c_min, c_max} SH takes the damping that minimises the damper's power into
        # the carbody, -c * v_cf * v_c (Eq. 7).
        chosen = damping_for_level(NUMPY, level, MINIMUM_DAMPING_NS_PER_M, MAXIMUM_DAMPING_NS_PER_M)
        power_W = [-damping * measurement.deflection_rate * measurement.carbody_velocity for damping in (1e4, 1.2e5)]
        assert -chosen * measurement.deflection_rate * measurement.carbody_velocity == pytest.approx(min(power_W))


def test_skyhook_hand_cases():
    assert value_of(Skyhook(), Measurement(0.0, 0.1, 0.0, 0.2)) == 1.0
    assert value_of(Skyhook(), Measurement(0.0, -0.1, 0.0, 0.2)) == 0.0
    assert value_of(Skyhook(), Measurement(0.0, 0.0, 0.0, 0.2)) == 0.0  # no strict sign: soft


def test_acceleration_driven_damper_is_hard_exactly_when_the_suspension_power_is_negative():
    # Build consistent measurements from the carbody equation m_c a_c = -k_s y_cf - c v_cf (paper Eq. 1), so that
    # a_c * v_cf = -P_s / m_c (Eq. 15) and ADD reads as c_max iff P_s < 0 (Eq. 16).
    rng = np.random.default_rng(2)
    add = AccelerationDrivenDamper()
    for _ in range(300):
        deflection_m, rate_m_per_s = rng.normal(0.0, 0.01), rng.normal(0.0, 0.05)
        damping = rng.uniform(MINIMUM_DAMPING_NS_PER_M, MAXIMUM_DAMPING_NS_PER_M)
        acceleration = (-SECONDARY_STIFFNESS_N_PER_M * deflection_m - damping * rate_m_per_s) / CARBODY_MASS_KG
        suspension_power_W = SECONDARY_STIFFNESS_N_PER_M * deflection_m * rate_m_per_s + damping * rate_m_per_s**2
        assert acceleration * rate_m_per_s == pytest.approx(-suspension_power_W / CARBODY_MASS_KG)
        level = value_of(add, Measurement(acceleration, 0.0, deflection_m, rate_m_per_s))
        assert level == (1.0 if suspension_power_W < 0 else 0.0)


def pdd_reference_damping(deflection_m, rate_m_per_s):
    """Eq. 19 as printed, coded independently of the force/inverse route."""
    k_s, c_min, c_max = SECONDARY_STIFFNESS_N_PER_M, MINIMUM_DAMPING_NS_PER_M, MAXIMUM_DAMPING_NS_PER_M
    if k_s * deflection_m * rate_m_per_s + c_max * rate_m_per_s**2 <= 0:
        return c_max
    if k_s * deflection_m * rate_m_per_s + c_min * rate_m_per_s**2 > 0:
        return c_min
    return -k_s * deflection_m / rate_m_per_s


def test_power_driven_damper_realised_as_a_force_is_equation_19_and_minimises_the_suspension_power():
    rng = np.random.default_rng(3)
    pdd = PowerDrivenDamper(secondary_stiffness_N_per_m=SECONDARY_STIFFNESS_N_PER_M)
    candidate_damping = np.linspace(MINIMUM_DAMPING_NS_PER_M, MAXIMUM_DAMPING_NS_PER_M, 20001)
    inside_band = 0
    for measurement in random_measurements(rng, 400):
        force_N = value_of(pdd, measurement)
        assert force_N == pytest.approx(SECONDARY_STIFFNESS_N_PER_M * measurement.deflection)
        damping = float(
            damping_for_force(
                NUMPY, force_N, measurement.deflection_rate, MINIMUM_DAMPING_NS_PER_M, MAXIMUM_DAMPING_NS_PER_M
            )
        )
        assert damping == pytest.approx(pdd_reference_damping(measurement.deflection, measurement.deflection_rate))
        if MINIMUM_DAMPING_NS_PER_M < damping < MAXIMUM_DAMPING_NS_PER_M:
            inside_band += 1
            assert damping == pytest.approx(
                -SECONDARY_STIFFNESS_N_PER_M * measurement.deflection / measurement.deflection_rate
            )
        # Eq. 20: argmin over [c_min, c_max] of |k_s y_cf v_cf + c v_cf^2|.
        power_W = np.abs(
            SECONDARY_STIFFNESS_N_PER_M * measurement.deflection * measurement.deflection_rate
            + candidate_damping * measurement.deflection_rate**2
        )
        best = candidate_damping[np.argmin(power_W)]
        assert damping == pytest.approx(best, abs=candidate_damping[1] - candidate_damping[0])
    assert inside_band > 20  # the continuous branch was exercised


@pytest.mark.parametrize(
    ("acceleration", "velocity", "rate", "expected"),
    [
        (10.0, 0.1, 0.2, 1.0),  # a_c^2 = 100 > a^2 v_c^2 = 0.89: ADD; a_c*v_cf > 0 -> hard
        (-10.0, 0.1, 0.2, 0.0),  # ADD; a_c*v_cf < 0 -> soft (SH alone would say hard)
        (0.5, 0.1, 0.2, 1.0),  # 0.25 < 0.89: SH; v_c*v_cf > 0 -> hard
        (0.5, -0.1, 0.2, 0.0),  # SH; v_c*v_cf < 0 -> soft (ADD alone would say hard)
    ],
)
def test_skyhook_add_hand_cases(acceleration, velocity, rate, expected):
    selector_rad_per_s = 2 * math.pi * 1.5
    strategy = SkyhookAdd(frequency_selector_rad_per_s=selector_rad_per_s)
    assert value_of(strategy, Measurement(acceleration, velocity, 0.0, rate)) == expected


def test_skyhook_add_follows_sh_below_and_add_above_the_selector_on_sinusoids():
    # For v_c = V sin(w t), a_c = V w cos(w t): |a_c| > a |v_c| is mostly true when w >> a and mostly false when
    # w << a, so SH-ADD agrees with ADD at high and with SH at low frequency for most of a cycle.
    rng = np.random.default_rng(4)
    selector_rad_per_s = 9.0
    strategy = SkyhookAdd(frequency_selector_rad_per_s=selector_rad_per_s)
    for frequency_rad_per_s, follows in ((0.5, Skyhook()), (200.0, AccelerationDrivenDamper())):
        time_s = rng.uniform(0.0, 2 * math.pi / frequency_rad_per_s, 400)
        agree = 0
        for t in time_s:
            velocity = 0.05 * math.sin(frequency_rad_per_s * t)
            acceleration = 0.05 * frequency_rad_per_s * math.cos(frequency_rad_per_s * t)
            measurement = Measurement(acceleration, velocity, 0.0, 0.03 * math.sin(frequency_rad_per_s * t + 1.0))
            agree += value_of(strategy, measurement) == value_of(follows, measurement)
        assert agree / len(time_s) > 0.9


def test_energy_flow_control_hand_case():
    strategy = EnergyFlowControl(c_sky_Ns_per_m=1.1e5, fractional_order=0.0, beta_s_per_m=20.0)
    measurement = Measurement(0.0, 0.05, 0.01, 0.0)  # beta * v_c = 1
    output = strategy.step(NUMPY, strategy.initial_state(), measurement)
    allocation = math.tanh(1.0)
    assert float(output.allocation) == pytest.approx(allocation, rel=1e-14)
    expected_N = allocation * (-1.1e5 * 0.05) + (1 - allocation) * SECONDARY_STIFFNESS_N_PER_M * 0.01
    assert float(output.value) == pytest.approx(expected_N, rel=1e-12)


def run(strategy, measurements):
    state = strategy.initial_state()
    values, allocations = [], []
    for measurement in measurements:
        output = strategy.step(NUMPY, state, measurement)
        state = output.state
        values.append(float(output.value))
        allocations.append(float(output.allocation))
    return np.array(values), np.array(allocations)


def test_energy_flow_control_with_zero_beta_is_the_isolation_branch_and_equals_pdd():
    measurements = random_measurements(np.random.default_rng(5), 300)
    forces_N, allocations = run(EnergyFlowControl(beta_s_per_m=0.0), measurements)
    np.testing.assert_array_equal(allocations, 0.0)
    pdd_forces_N, _ = run(PowerDrivenDamper(), measurements)
    np.testing.assert_allclose(forces_N, pdd_forces_N, rtol=1e-15)


def test_energy_flow_control_with_full_allocation_and_zero_order_is_linear_skyhook():
    measurements = random_measurements(np.random.default_rng(6), 300)
    strategy = EnergyFlowControl(c_sky_Ns_per_m=8.0e4, fractional_order=0.0, beta_s_per_m=1e6)
    forces_N, allocations = run(strategy, measurements)
    velocities = np.array([measurement.carbody_velocity for measurement in measurements])
    significant = np.abs(velocities) > 1e-3  # tanh((1e6 * 1e-3)^4) = 1 in float64
    np.testing.assert_array_equal(allocations[significant], 1.0)
    np.testing.assert_allclose(forces_N[significant], -8.0e4 * velocities[significant], rtol=1e-12)
    assert np.all(forces_N * velocities <= 0)  # skyhook force always opposes the carbody velocity


def test_energy_flow_control_kinetic_branch_is_minus_c_sky_times_the_fractional_filter():
    rng = np.random.default_rng(8)
    time_s = np.arange(0.0, 3.0, 1e-3)
    velocities = 0.04 * np.sin(2 * math.pi * 0.8 * time_s) + 0.002 * rng.standard_normal(time_s.size)
    measurements = [Measurement(0.0, float(v), 0.0, 0.0) for v in velocities]
    strategy = EnergyFlowControl(c_sky_Ns_per_m=1.1e5, fractional_order=0.2, beta_s_per_m=20.0)
    forces_N, allocations = run(strategy, measurements)
    sos = strategy.fractional_operator.cascade.to_sos()
    filtered, _ = scipy.signal.sosfilt(sos, velocities, zi=scipy.signal.sosfilt_zi(sos) * velocities[0])
    np.testing.assert_allclose(allocations, np.tanh((20.0 * velocities) ** 4), rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(forces_N, -1.1e5 * allocations * filtered, rtol=1e-9, atol=1e-9)
    assert np.all((allocations >= 0) & (allocations <= 1))


def test_allocation_rises_with_carbody_velocity_and_is_flat_at_rest():
    strategy = EnergyFlowControl(beta_s_per_m=20.0)
    velocities = np.linspace(0.0, 0.2, 201)
    allocations = np.array([float(strategy.allocation_factor(NUMPY, v)) for v in velocities])
    assert np.all(np.diff(allocations) >= 0)
    assert allocations[0] == 0.0 and allocations[-1] == pytest.approx(1.0)
    # Near rest lambda ~ (beta v_c)^4: flat, so noise of a few mm/s hardly moves it.
    assert float(strategy.allocation_factor(NUMPY, 1e-3)) == pytest.approx((20.0 * 1e-3) ** 4, rel=1e-9)


def test_one_symbolic_step_serves_other_tuning_settings():
    import casadi

    from efclab.backend import CASADI

    template = EnergyFlowControl()
    assert set(template.tunable_parameters()) == {
        "c_sky_Ns_per_m",
        "fractional_order",
        "beta_s_per_m",
        "isolation_stiffness_N_per_m",
    }
    names = list(template.tunable_parameters())
    state = casadi.SX.sym("state", template.state_size)
    signals = casadi.SX.sym("signals", 4)
    parameters = casadi.SX.sym("parameters", len(names))
    symbolic = template.with_parameters({name: parameters[index] for index, name in enumerate(names)})
    assert symbolic.name == "efc" and symbolic.demand is Demand.FORCE and symbolic.state_size == 8
    output = symbolic.step(CASADI, state, Measurement(*(signals[index] for index in range(4))))
    function = casadi.Function("efc", [state, signals, parameters], [output.state, output.value, output.allocation])
    # Another alpha changes every section coefficient: computed inside the step from the symbolic order.
    other = EnergyFlowControl(c_sky_Ns_per_m=2.0e5, fractional_order=-0.3, beta_s_per_m=35.0)
    numeric_state = symbolic_state = other.initial_state()
    for measurement in random_measurements(np.random.default_rng(9), 100):
        numeric = other.step(NUMPY, numeric_state, measurement)
        symbolic_state, value, allocation = function(
            symbolic_state,
            [
                measurement.carbody_acceleration,
                measurement.carbody_velocity,
                measurement.deflection,
                measurement.deflection_rate,
            ],
            [other.tunable_parameters()[name] for name in names],
        )
        numeric_state = numeric.state
        np.testing.assert_allclose(np.array(symbolic_state).ravel(), numeric_state, rtol=1e-12, atol=1e-15)
        assert float(value) == pytest.approx(float(numeric.value), rel=1e-12, abs=1e-9)
        assert float(allocation) == pytest.approx(float(numeric.allocation), rel=1e-12, abs=1e-15)


def test_with_numeric_parameters_gives_a_validated_copy():
    strategy = EnergyFlowControl().with_parameters({"fractional_order": -0.2, "beta_s_per_m": 5.0})
    assert strategy == EnergyFlowControl(fractional_order=-0.2, beta_s_per_m=5.0)
    assert Passive("soft").with_parameters({"level": 0.7}).name == "hard"
    assert Skyhook().tunable_parameters() == {} and AccelerationDrivenDamper().tunable_parameters() == {}
    with pytest.raises(InputError, match="no tunable parameter"):
        EnergyFlowControl().with_parameters({"band_low_rad_per_s": 0.1})
    with pytest.raises(InputError, match="fractional_order|alpha"):
        EnergyFlowControl().with_parameters({"fractional_order": 1.2})


def test_every_demand_becomes_a_damping_inside_the_band():
    for name in STRATEGY_NAMES:
        strategy = make_strategy(name)
        state = strategy.initial_state()
        for measurement in random_measurements(np.random.default_rng(10), 50):
            output = strategy.step(NUMPY, state, measurement)
            state = output.state
            damping = float(
                damping_for_demand(
                    NUMPY,
                    strategy.demand,
                    output.value,
                    measurement,
                    MINIMUM_DAMPING_NS_PER_M,
                    MAXIMUM_DAMPING_NS_PER_M,
                )
            )
            assert MINIMUM_DAMPING_NS_PER_M <= damping <= MAXIMUM_DAMPING_NS_PER_M


def test_unknown_strategy_is_an_input_error_naming_it_and_the_valid_ones():
    with pytest.raises(InputError, match=r"'skyhoook'.*soft, hard, sh, add, pdd, shadd, efc"):
        make_strategy("skyhoook")


def test_bad_settings_are_input_errors():
    with pytest.raises(InputError, match="unknown setting.*c_sky"):
        make_strategy("efc", c_sky=1e5)
    with pytest.raises(InputError, match="beta_s_per_m"):
        make_strategy("efc", beta_s_per_m=-1.0)
    with pytest.raises(InputError, match="fractional_order|alpha"):
        make_strategy("efc", fractional_order=1.5)
    with pytest.raises(InputError, match="takes no settings"):
        make_strategy("soft", level=0.5)
    with pytest.raises(InputError, match="unknown setting"):
        make_strategy("sh", gain=1.0)
    assert make_strategy("efc", c_sky_Ns_per_m=9e4, fractional_order=0.1, beta_s_per_m=10.0).c_sky_Ns_per_m == 9e4


def test_settings_round_trip_through_make_strategy():
    for name in STRATEGY_NAMES:
        strategy = make_strategy(name)
        assert make_strategy(name, **strategy.settings()) == strategy
