"""Closed-loop runs: energy bookkeeping, the baselines' ordering and limits, failure handling."""

from __future__ import annotations

import time

import numpy as np
import pytest

from controllers.base import Command
from controllers.registry import CONTROLLERS
from models.layout import Input, State
from workbench.sim.closed_loop import Sim
from workbench.sim.metrics import run_metrics, with_deviation
from workbench.sim.scenarios import BrakingProfile, Scenario, SteeringProfile, resolve_driver
from workbench.sim.simulator import SimulationSettings, Simulator

BASELINES = ("friction_only", "phased_regen")


def short_scenario(decel=0.58, fraction=0.6, duration=6.0, mu=0.3):
    """The paper's manoeuvre compressed: steer from 0.5 s, brake from 2.5 s."""
    steering = (
        SteeringProfile(t_start=0.5, lateral_accel_fraction=fraction)
        if fraction
        else SteeringProfile(delta_0=0.0)
    )
    return Scenario(
        name="short",
        mu=mu,
        steering=steering,
        braking=BrakingProfile(t_start=2.5, decel=decel),
        duration=duration,
    )


def run(car, simulator, name, scenario):
    spec = CONTROLLERS[name]
    driver = resolve_driver(car, scenario)
    result = simulator.run(driver, spec.build(car, spec.tuning()))
    return driver, result


@pytest.fixture(scope="module")
def scenario_1_runs(car, simulator):
    return {name: run(car, simulator, name, short_scenario()) for name in BASELINES}


def test_energy_bookkeeping(car, scenario_1_runs):
    p = car.params
    driver, result = scenario_1_runs["phased_regen"]
    tr = result.trace
    assert result.status == "ok"
    m = run_metrics(with_deviation(tr, 0.01), driver.braking_start, 0.01)
    # the recuperated energy is the motor's electrical power integrated over the braking: here by
    # trapezoids over the trace's applied torque and front wheel speeds, which the plant
    # integrates by RK4 between the samples through the actuator lag (measured: 5e-4 apart)
    t = tr.t.to_numpy()
    omega_front = 0.5 * (tr.omega_1r.to_numpy() + tr.omega_1l.to_numpy())
    power = np.asarray(car.powertrain.motor_power.map(len(t))(tr.M_rb.to_numpy(), omega_front))
    braking = t >= driver.braking_start
    integral = np.trapezoid(power.ravel()[braking], t[braking])
    assert m["recuperated_energy_J"] == pytest.approx(integral, rel=2e-3)
    assert m["recuperated_energy_J"] <= m["braking_energy_J"] * p.motor.efficiency.max()
    assert m["stored_energy_J"] < m["recuperated_energy_J"]
    # braking energy <= the drop of kinetic energy (tyre slip takes the rest)
    v = p.vehicle
    kinetic = 0.5 * v.m * (tr.u_f**2 + tr.v**2) + 0.5 * v.I_z * tr.r**2
    kinetic += 0.5 * v.I_w * (tr.omega_1r**2 + tr.omega_1l**2 + tr.omega_2r**2 + tr.omega_2l**2)
    start = np.searchsorted(tr.t.to_numpy(), driver.braking_start)
    drop = kinetic.iloc[start] - kinetic.iloc[-1]
    assert m["braking_energy_J"] <= drop
    assert m["braking_energy_J"] > 0.8 * drop  # and it is most of it on this mild stop
    # SoC rises by the stored charge: eta_c x (U_oc I) dt / (U_oc x capacity)
    voc = float(np.interp(tr.soc.mean(), p.battery.soc, p.battery.voc))
    expected = p.battery.coulombic_eff * tr.E_stored.iloc[-1] / (voc * 3600 * p.battery.capacity_Ah)
    assert tr.soc.iloc[-1] - tr.soc.iloc[0] == pytest.approx(expected, rel=0.01)


def test_phased_regen_recovers_more_and_respects_the_motor_limit(car, scenario_1_runs):
    energies = {}
    for name, (driver, result) in scenario_1_runs.items():
        tr = result.trace
        assert result.status == "ok"
        assert np.all(tr.M_rb <= tr.motor_limit * (1 + 1e-9) + 1e-9)
        assert np.all(tr.M_rb_cmd.dropna() >= 0)
        energies[name] = run_metrics(with_deviation(tr, 0.01), driver.braking_start, 0.01)[
            "recuperated_energy_J"
        ]
    assert energies["friction_only"] == 0.0
    # on this mild stop (0.58 m/s^2, within the motor's limit) the motor brakes alone, so its
    # energy over the braking energy is a weighted mean of the motor's efficiency along the run:
    # between the efficiency map's least and largest value at the run's operating points
    driver, result = scenario_1_runs["phased_regen"]
    tr = result.trace
    braking = tr[tr.t >= driver.braking_start]
    assert (braking[["M_fr1r", "M_fr1l", "M_fr2r", "M_fr2l"]].to_numpy() == 0.0).all()
    gear = car.params.motor.gear_ratio
    pulling = braking[braking.M_rb > 1.0]
    omega_m = gear * 0.5 * (pulling.omega_1r + pulling.omega_1l).to_numpy()
    eta = np.asarray(
        car.powertrain.efficiency.map(len(pulling))(omega_m, pulling.M_rb.to_numpy() / gear)
    )
    m = run_metrics(with_deviation(tr, 0.01), driver.braking_start, 0.01)
    ratio = energies["phased_regen"] / m["braking_energy_J"]
    assert eta.min() - 1e-3 <= ratio <= eta.max() + 1e-3


def test_no_braking_no_steering_keeps_its_line(car, simulator):
    _, result = run(car, simulator, "phased_regen", short_scenario(decel=0.0, fraction=None))
    tr = result.trace
    assert result.status == "ok" and len(tr) == 601
    assert np.abs(tr[["y", "psi", "v", "r", "phi"]].to_numpy()).max() < 1e-12
    assert np.all(tr[[f"{n}" for n in Input.names()]].to_numpy() == 0.0)


class _OneSidedBrake:
    def reset(self, context):
        pass

    def step(self, t, z, reference):
        return Command(Input.vector(M_fr1l=1500.0, M_fr2l=1500.0) * (t > 1.0))


class _Raises:
    def reset(self, context):
        pass

    def step(self, t, z, reference):
        if t > 0.5:
            raise RuntimeError("solver diverged")
        return Command(np.zeros(5))


class _NaN(_Raises):
    def step(self, t, z, reference):
        return Command(np.full(5, np.nan))


def test_a_spin_out_ends_the_run_as_its_outcome_keeping_the_log(car, simulator):
    driver = resolve_driver(car, short_scenario(decel=0.0, fraction=None, duration=10.0))
    result = simulator.run(driver, _OneSidedBrake())
    assert result.status == "spin-out" and "spin-out" in result.reason
    assert 100 < len(result.trace) < 1001
    # the state it ended in is logged whole: its outputs and the demand beside it
    last = result.trace.iloc[-1]
    assert np.isfinite(last[["psi", "a_y", "P_batt", "decel_cmd"]].to_numpy(float)).all()
    assert f"at t = {last.t:.2f} s" in result.reason  # the time of the state it ended in


@pytest.mark.parametrize(
    ("controller", "words"), [(_Raises(), "RuntimeError"), (_NaN(), "non-finite torques")]
)
def test_a_broken_controller_fails_its_run_with_the_reason(car, simulator, controller, words):
    driver = resolve_driver(car, short_scenario())
    result = simulator.run(driver, controller)
    assert result.status == "failed" and words in result.reason
    assert len(result.trace) >= 1 and result.trace["t"].notna().all()


class _StepCommand:
    """From 0.5 s: 300 N m at the rear right wheel, -500 N m at the front right (a negative
    command) and 1e5 N m of motor torque (beyond its limit)."""

    def reset(self, context):
        pass

    def step(self, t, z, reference):
        return Command(Input.vector(M_fr2r=300.0, M_fr1r=-500.0, M_rb=1e5) * (t >= 0.5 - 1e-9))


def test_the_actuators_lag_and_clip_what_they_are_asked(car):
    """On the paper's loop (one first-order lag, tau 50 ms here) each torque moves over a
    sample toward what its actuator is asked, held: T(k+1) = a + (T(k) - a) exp(-Ts / tau), a
    the command with a negative one none and the motor's at most its limit at sample k (to
    1e-8: the plant integrates the lag by RK4); the held step reaches its wheel as
    300 (1 - exp(-(t - 0.5) / tau)); the log keeps the commands as given."""
    tau, Ts = 0.05, 0.01
    simulator = Simulator(car, SimulationSettings(actuator_tau_s=tau))
    driver = resolve_driver(car, short_scenario(decel=0.0, fraction=None))
    tr = simulator.run(driver, _StepCommand()).trace
    t = tr.t.to_numpy()
    after = t >= 0.5
    expected = 300.0 * (1.0 - np.exp(-(t[after] - 0.5) / tau))
    np.testing.assert_allclose(tr.M_fr2r.to_numpy()[after], expected, rtol=1e-8, atol=1e-9)
    commanded = after[:-1]  # the last sample logs no command: the run ends there
    assert (tr.M_fr1r_cmd[:-1][commanded] == -500.0).all()
    assert (tr.M_rb_cmd[:-1][commanded] == 1e5).all()
    decay = np.exp(-Ts / tau)
    for name in ("M_fr1r", "M_fr2r", "M_rb"):
        applied, asked = tr[name].to_numpy(), np.maximum(tr[f"{name}_cmd"].to_numpy(), 0.0)
        if name == "M_rb":
            asked = np.minimum(asked, tr.motor_limit.to_numpy())
        target = asked[:-1]
        np.testing.assert_allclose(applied[1:], target + (applied[:-1] - target) * decay,
                                   rtol=1e-8, atol=1e-8)  # fmt: skip
    assert (tr.M_fr1r == 0.0).all() and tr.M_rb.max() > 400.0


def _state(car, u_f=20.0, v=0.0, r=0.0, heading_deg=0.0, wheel_speed=None, psi_ref_deg=0.0,
           rear_left=None):  # fmt: skip
    """A closed-loop state at speed u_f [m/s], lateral velocity v, yaw rate r and heading error
    [deg] (psi - psi_ref, the path's heading psi_ref), its wheels rolling freely (or at
    ``wheel_speed``; the rear left one at ``rear_left``) [rad/s]."""
    s = np.zeros(Sim.size())
    s[Sim.u_f], s[Sim.v], s[Sim.r] = u_f, v, r
    s[Sim.psi], s[Sim.psi_ref] = np.radians(heading_deg + psi_ref_deg), np.radians(psi_ref_deg)
    rolling = u_f / car.params.vehicle.R if wheel_speed is None else wheel_speed
    s[Sim.omega_1r : Sim.omega_2l + 1] = rolling
    if rear_left is not None:
        s[Sim.omega_2l] = rear_left
    return s


@pytest.mark.parametrize(
    ("state", "status", "says"),
    [
        ({}, "ok", ""),
        ({"u_f": 0.5}, "ok", "stopped at t = 3.00 s"),  # below the stop speed, 1 m/s
        ({"r": 6.0}, "failed", "exploding state"),  # |r| beyond 5 rad/s
        ({"u_f": -1.0, "wheel_speed": 0.0}, "failed", "exploding state"),
        ({"wheel_speed": -2.0}, "failed", "exploding state"),  # a wheel turning backwards
        ({"rear_left": -2.0}, "failed", "exploding state"),  # the last of the four alone
        ({"v": 20.0 * np.tan(np.radians(25.0))}, "spin-out", "side slip 25.0 deg beyond 20"),
        ({"heading_deg": 70.0}, "spin-out", "heading error 70.0 deg beyond 60"),
        ({"heading_deg": 70.0, "psi_ref_deg": 30.0}, "spin-out", "error 70.0 deg beyond 60"),
        ({"r": np.nan}, "failed", "non-finite state"),
    ],
)
def test_each_way_a_run_ends(car, state, status, says):
    simulator = Simulator(car, SimulationSettings())
    verdict = simulator._verdict(_state(car, **state), 3.0)
    assert verdict[0] == status and says in verdict[1]
    assert (verdict[1] == "") == (not says)


def test_a_stop_ends_the_run_below_the_stop_speed(car, simulator):
    driver = resolve_driver(car, short_scenario(decel=5.0, fraction=None, duration=20.0, mu=0.8))
    spec = CONTROLLERS["phased_regen"]
    result = simulator.run(driver, spec.build(car, spec.tuning()))
    u_f = result.trace.u_f.to_numpy()
    assert result.status == "ok" and result.reason.startswith("stopped at t = ")
    assert u_f[-1] < 1.0 <= u_f[-2]


class _Counting:
    """Sample k's command: no torque, k + 1 µs of wall time, k iterations, a fallback every
    third sample and one statistic k / 2."""

    def reset(self, context):
        self.k, self.sample_time = 0, context.sample_time

    def step(self, t, z, reference):
        k, self.k = self.k, self.k + 1
        status = "fallback" if k % 3 == 0 else "ok"
        return Command(np.zeros(5), 1000 * (k + 1), k, status, {"half": k / 2})


def test_the_log_keeps_each_samples_command_statistics_and_the_drivers_steer(car, simulator):
    """The trace holds what the controller reported for each sample (its wall time in µs, its
    iterations, its statistics as stat_ columns; the statuses beside), and in open loop the
    steering angle at each sample is the scenario's steer at that time (the rate over a sample
    is its steer's change over that sample)."""
    driver = resolve_driver(car, short_scenario(decel=0.0, duration=2.0))
    controller, start = _Counting(), time.perf_counter()
    result = simulator.run(driver, controller)
    assert controller.sample_time == 0.01  # the run's sample, handed over at reset
    assert 0.0 < result.wall_time_s <= time.perf_counter() - start
    tr = result.trace
    k = np.arange(len(tr) - 1)  # the last row is the state after the last command
    np.testing.assert_array_equal(tr.solve_time_us.to_numpy()[k], k + 1.0)  # ns / 1e3
    np.testing.assert_array_equal(tr.iterations.to_numpy()[k], k)
    np.testing.assert_array_equal(tr.stat_half.to_numpy()[k], k / 2)
    assert result.controller_status[:4] == ["fallback", "ok", "ok", "fallback"]
    assert len(result.controller_status) == len(k)
    steer = np.array([driver.steer(t) for t in tr.t])
    assert np.ptp(steer) > 0.005  # the steer ramps in from 0.5 s (to 0.0062 rad)
    np.testing.assert_allclose(tr.delta.to_numpy(), steer, rtol=1e-9, atol=1e-12)


def test_a_path_followers_rate_is_what_the_simulator_steers_with(car, simulator):
    """With a preview driver the steer moves each sample by the rate a fresh follower returns
    on the logged state (position, heading, speed, steer), replayed sample by sample."""
    from workbench.sim.driver import PathFollower

    scenario = Scenario.model_validate({
        "name": "lane", "speed_kmh": 80.0, "mu": 0.3, "duration": 3.0,
        "driver": {"kind": "preview", "path": {"kind": "lane", "y_m": 1.0}},
        "braking": {"decel": 0.0, "t_start": 100.0},
    })  # fmt: skip
    _, result = run(car, simulator, "friction_only", scenario)
    tr = result.trace
    Ts = 0.01
    follower = PathFollower(scenario.driver, car.params.vehicle.L, Ts)
    rates = [follower.rate(row.x, row.y, row.psi, np.hypot(row.u_f, row.v), row.delta)
             for row in tr.iloc[:-1].itertuples()]  # fmt: skip
    assert np.abs(rates).max() > 0.01  # it steers toward the lane 1 m to its left
    np.testing.assert_allclose(np.diff(tr.delta.to_numpy()), np.asarray(rates) * Ts,
                               rtol=1e-9, atol=1e-12)  # fmt: skip


def test_a_steady_start_begins_in_the_solved_turn(car, simulator):
    """A steady start (ISO 7975's, 5 m/s^2 on a 100 m circle): the run's first state is the
    steady-state solver's turn, not a straight free roll, and with the steer held the car
    stays in it (its yaw rate within 0.5 % over the first half second)."""
    scenario = Scenario.model_validate({"name": "steady", "manoeuvre": {
        "kind": "iso7975", "radius_m": 100.0, "lateral_accel": 5.0, "decel": 0.0}})  # fmt: skip
    driver, result = run(car, simulator, "friction_only", scenario)
    tr = result.trace
    names = ["u_f", "v", "r"]
    first = tr[names].iloc[0].to_numpy()
    np.testing.assert_allclose(first, [driver.x0[State[n]] for n in names], rtol=1e-12)
    assert first[2] == pytest.approx(np.sqrt(5.0 * 100.0) / 100.0, rel=0.02)  # V / R
    np.testing.assert_allclose(tr.r[tr.t <= 0.5], first[2], rtol=5e-3)


def test_the_nominal_path_rides_on_the_car_until_the_braking_starts(scenario_1_runs):
    """Before the braking command (2.5 s) the nominal path is put on the car at every sample
    (x_ref, y_ref = x, y; its course the car's less beta_ref); from the braking start it runs
    on by itself, so the car's deviation from it is the braking's doing; the trace logs the
    driver's deceleration demand at each sample."""
    driver, result = scenario_1_runs["phased_regen"]
    tr = result.trace
    t = tr.t.to_numpy()
    before = (t > 0.0) & (t < driver.braking_start - 1e-9)
    np.testing.assert_array_equal(tr.x_ref[before], tr.x[before])
    np.testing.assert_array_equal(tr.y_ref[before], tr.y[before])
    gap = np.hypot(tr.x - tr.x_ref, tr.y - tr.y_ref).to_numpy()
    assert (gap[t >= driver.braking_start - 1e-9] > 0.0).all()  # 2e-6 m at 2.5 s
    np.testing.assert_array_equal(tr.decel_cmd, [driver.decel(ti) for ti in t])
