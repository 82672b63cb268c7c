"""Motor and battery maps: limits, smooth fits against the ADVISOR tables, Rint closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from models.powertrain import Battery, Motor, powertrain_functions


# per test, not per module (building the expressions takes milliseconds): the mutation
# check maps a test to the model functions it calls, and a module fixture's calls would
# count for the module's first test only (docs/testing.md)
@pytest.fixture
def pt(params):
    return powertrain_functions(params)


def test_regen_limit_is_zero_at_standstill_and_fits_the_table(params, pt):
    m = params.motor
    assert float(pt.regen_limit(0.0)) == 0.0
    wheel_speed = m.speed / m.gear_ratio
    shaft = np.asarray(pt.regen_limit.map(m.speed.size)(wheel_speed)).ravel() / m.gear_ratio
    above = m.speed >= 1000 * np.pi / 30  # the fade (paper Fig. 4 shading) acts below
    np.testing.assert_allclose(shaft[above], m.max_gen_torque[above], rtol=0.01)
    assert np.all(shaft <= m.max_gen_torque.max() * (1 + 1e-12))
    # monotone fade-in, then a falling constant-power branch
    dense = np.asarray(pt.regen_limit.map(2000)(np.linspace(0, 133, 2000))).ravel()
    peak = dense.argmax()
    assert np.all(np.diff(dense[:peak]) >= 0) and np.all(np.diff(dense[peak:]) <= 1e-9)


def test_regen_force_at_100_kmh_is_about_1_6_kN(params, pt):
    """docs/modelling.md: ~1.6 kN at the wheels at 100 km/h with the default gear."""
    R = params.vehicle.R
    force = float(pt.regen_limit(100 / 3.6 / R)) / R
    assert force == pytest.approx(1600, rel=0.03)


def test_efficiency_map_fits_the_table_and_stays_in_0_1(params, pt):
    m = params.motor
    w, t = np.meshgrid(m.speed, m.gen_torque, indexing="ij")
    at_grid = np.asarray(pt.efficiency.map(w.size)(w.ravel(), t.ravel())).reshape(w.shape)
    assert np.abs(at_grid - m.efficiency).max() < 0.01
    wd, td = np.meshgrid(
        np.linspace(0, m.speed[-1], 300), np.linspace(0, m.gen_torque[-1], 200), indexing="ij"
    )
    dense = np.asarray(pt.efficiency.map(wd.size)(wd.ravel(), td.ravel())).ravel()
    assert dense.min() > 0.0 and dense.max() < 1.0
    # no ringing outside the table's own range
    assert dense.min() >= m.efficiency.min() - 0.01 and dense.max() <= m.efficiency.max() + 0.01


def test_electrical_power_is_the_tables_efficiency_times_the_mechanical(params, pt):
    """P = eta(omega_m, T_m) M omega at 100 km/h, with the shaft speed and torque through the
    gear, and eta within its ADVISOR cell's corners (0.01 beyond them: the fit's tolerance at the
    nodes, test above)."""
    m = params.motor
    omega = 100 / 3.6 / params.vehicle.R
    omega_m = m.gear_ratio * omega
    for M in (50.0, 200.0, 500.0):
        torque = M / m.gear_ratio
        power = float(pt.motor_power(M, omega))
        eta = float(pt.efficiency(omega_m, torque))
        assert power == pytest.approx(eta * M * omega, rel=1e-12)
        i = np.searchsorted(m.speed, omega_m) - 1
        j = np.searchsorted(m.gen_torque, torque) - 1
        corners = m.efficiency[i : i + 2, j : j + 2]
        assert corners.min() - 0.01 <= power / (M * omega) <= corners.max() + 0.01


@given(P=st.floats(-2e4, 1.2e5), soc=st.floats(0.05, 0.95))
@settings(
    max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
def test_battery_current_solves_the_rint_equation(params, pt, P, soc):
    battery = Battery(params.battery)
    I, dsoc, P_stored, _, V = (float(v) for v in pt.battery(P, soc))
    voc = float(battery.voc(soc))
    R = float(battery.resistance(P, soc))
    assert (voc + R * I) * I == pytest.approx(P, rel=1e-10, abs=1e-6)
    assert np.sign(I) == np.sign(P) or abs(P) < 1e-6
    # the Rint closed form, solved here by the quadratic formula, and the energy balance: the
    # cells store the terminals' power less the resistance's loss R I^2
    closed = (np.sqrt(voc**2 + 4 * R * P) - voc) / (2 * R)
    current = I
    assert current == pytest.approx(closed, rel=1e-9, abs=1e-9)
    assert P_stored == pytest.approx(P - R * closed**2, rel=1e-9, abs=1e-6)
    assert pytest.approx(P, rel=1e-10, abs=1e-6) == V * I  # the terminals carry P
    assert P_stored <= P + 1e-9  # the resistance only takes
    if abs(P) > 10 * params.battery.P_eps:  # outside the smooth charge/discharge blend
        eta = params.battery.coulombic_eff if P > 0 else 1.0
        assert dsoc == pytest.approx(eta * I / (3600 * params.battery.capacity_Ah), rel=1e-7)


def test_charge_power_limit_reaches_the_voltage_limit(params, pt):
    battery = Battery(params.battery)
    for soc in (0.2, 0.6, 0.9):
        P_max = float(pt.battery(0.0, soc)[3])
        I = float(pt.battery(P_max, soc)[0])
        terminal = P_max / I
        assert terminal == pytest.approx(params.battery.v_max, rel=1e-9)
        assert float(battery.voc(soc)) < terminal
    limits = [float(pt.battery(0.0, s)[3]) for s in (0.2, 0.6, 0.9, 0.99)]
    assert np.all(np.diff(limits) < 0)  # a fuller battery accepts less


def test_battery_tables_are_interpolated_exactly(params):
    battery = Battery(params.battery)
    for s, voc, r in zip(params.battery.soc, params.battery.voc, params.battery.r_chg, strict=True):
        assert float(battery.voc(s)) == pytest.approx(voc, rel=1e-12)
        assert float(battery.r_chg(s)) == pytest.approx(r, rel=1e-10)


def test_regen_limit_fades_in_as_its_parameter_file_says(params, pt):
    """powertrain.yaml: the limit is the map's times tanh((omega_m / omega_fade)^2): it starts
    quadratically (a quarter at half the speed, near standstill), is tanh(1) of the map's
    curve at omega_fade (about 5 km/h at the wheels) and at least 99 % of it from 10 km/h."""
    m = params.motor
    unfaded = Motor(m.model_copy(update={"omega_fade": 1e-9}))  # the map's curve alone

    def share(wheel_speed):
        return float(pt.regen_limit(wheel_speed)) / float(unfaded.max_regen_torque(wheel_speed))

    slow = 0.02 * m.omega_fade / m.gear_ratio
    assert share(slow) / share(2.0 * slow) == pytest.approx(0.25, rel=1e-3)
    assert share(m.omega_fade / m.gear_ratio) == pytest.approx(np.tanh(1.0), rel=1e-9)
    radius = params.vehicle.R
    assert share(10.0 / 3.6 / radius) >= 0.99


def test_internal_resistance_blends_over_its_stated_width(params):
    """powertrain.yaml: R = R_dis + (R_chg - R_dis) (1 + tanh(P / P_eps)) / 2, P_eps = 200 W:
    the mean of the two at rest, 88 % of the way to the charge resistance at +P_eps, 12 % at
    -P_eps, and within 1e-8 of either beyond 10 P_eps."""
    battery, P_eps, soc = Battery(params.battery), params.battery.P_eps, 0.6
    r_chg, r_dis = float(battery.r_chg(soc)), float(battery.r_dis(soc))
    assert r_chg != r_dis

    def towards_charge(P):
        return (float(battery.resistance(P, soc)) - r_dis) / (r_chg - r_dis)

    assert towards_charge(0.0) == pytest.approx(0.5, rel=1e-12)
    assert towards_charge(P_eps) == pytest.approx((1 + np.tanh(1.0)) / 2, rel=1e-12)
    assert towards_charge(-P_eps) == pytest.approx((1 - np.tanh(1.0)) / 2, rel=1e-12)
    assert towards_charge(10 * P_eps) == pytest.approx(1.0, abs=1e-8)
    assert towards_charge(-10 * P_eps) == pytest.approx(0.0, abs=1e-8)
