"""Steering profiles of the standards and the standards' outputs: known answers on synthetic
traces, the sine-with-dwell shape, a steady circle, ISO 7975's ratio without braking."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.registry import CONTROLLERS
from models.steady_state import SteadyStateSolver
from workbench.sim.scenarios import (
    G_STANDARD,
    BrakingProfile,
    Scenario,
    SineWithDwell,
    SteeringProfile,
    resolve_driver,
)
from workbench.sim.standards import (
    iso7975_yaw_ratio,
    lateral_displacement,
    sine_with_dwell_outputs,
    sine_with_dwell_verdict,
)

T = np.arange(0.0, 6.0, 0.001)


def test_yaw_rate_ratios_of_a_known_trace():
    """Peak 0.5 rad/s at 1.6 s; 0.1 at completion + 1 s, 0.05 at completion + 1.75 s."""
    completion = 1.0 + 1 / 0.7 + 0.5
    r = np.interp(T, [0, 1, 1.6, 2.0, completion + 1, completion + 1.75, 6],
                  [0, 0, 0.5, 0.3, 0.1, 0.05, 0])  # fmt: skip
    zero = np.zeros_like(T)
    out = sine_with_dwell_outputs(T, r, zero, zero, zero, 1.0, 0.7, completion)
    assert out["first_yaw_peak"] == pytest.approx(0.5)
    assert out["yaw_ratio_1s"] == pytest.approx(0.2, abs=1e-4)  # knots between grid points
    assert out["yaw_ratio_1.75s"] == pytest.approx(0.1, abs=1e-4)
    assert sine_with_dwell_verdict(out, amplitude_A=None)
    assert not sine_with_dwell_verdict(out | {"yaw_ratio_1s": 0.36}, amplitude_A=None)


@pytest.mark.parametrize(("gain", "passes"), [(1.6, True), (1.5, False)])
def test_lateral_displacement_at_1_07_s_of_a_known_path(gain, passes):
    """A path that leaves its heading (0.3 rad) by gain (t - 1)^2: 1.6 gives 1.832 m at
    1.07 s after the start of steer (>= 1.83), 1.5 gives 1.717 m."""
    psi0, tau = 0.3, np.clip(T - 1.0, 0.0, None)
    along, across = 22.0 * T, gain * tau**2
    x = along * math.cos(psi0) - across * math.sin(psi0)
    y = along * math.sin(psi0) + across * math.cos(psi0)
    psi = np.full_like(T, psi0)
    d = lateral_displacement(T, x, y, psi, 1.0, 1.07)
    assert d == pytest.approx(gain * 1.07**2, rel=1e-6)
    r = np.interp(T, [0, 1.5, 6], [0, 0.4, 0])
    out = sine_with_dwell_outputs(T, r, x, y, psi, 1.0, 0.7, 2.93) | {
        "yaw_ratio_1s": 0.1, "yaw_ratio_1.75s": 0.1}  # fmt: skip
    assert sine_with_dwell_verdict(out, amplitude_A=5.0) is passes
    assert sine_with_dwell_verdict(out, amplitude_A=4.0)  # below 5A the displacement is not due


def test_sine_with_dwell_shape_and_amplitude_from_A(car):
    profile = SineWithDwell(kind="sine_with_dwell", t_start=1.0, amplitude_A=2.0)
    scenario = Scenario(name="swd", speed_kmh=80.0, mu=1.0, steering=profile,
                        braking=BrakingProfile(decel=0.0), duration=5.0)  # fmt: skip
    driver = resolve_driver(car, scenario)
    a_y = 0.3 * G_STANDARD
    A = SteadyStateSolver(car.vehicle, car.plant).at_lateral_acceleration(80 / 3.6, a_y, 1.0)
    assert driver.delta_0 == pytest.approx(2.0 * A.delta, rel=1e-12)
    period = 1 / 0.7
    assert driver.steer(1.0 + period / 4) == pytest.approx(driver.delta_0)
    dwell = np.linspace(1.0 + 0.75 * period, 1.0 + 0.75 * period + 0.5, 7)
    np.testing.assert_allclose([driver.steer(t) for t in dwell], -driver.delta_0, rtol=1e-9)
    assert driver.steer(profile.completion) == pytest.approx(0.0, abs=1e-12)
    assert driver.steer(profile.completion + 0.3) == 0.0 and driver.steer(0.9) == 0.0


def _circle(radius: float, decel: float, duration: float = 14.0) -> Scenario:
    return Scenario(name="circle", speed_kmh=80.0, mu=0.9, duration=duration,
                    steering=SteeringProfile(t_start=0.5, ramp_s=1.0, radius_m=radius),
                    braking=BrakingProfile(t_start=10.0, ramp_s=0.5, decel=decel))  # fmt: skip


def test_steady_circle_steer_drives_its_radius_and_iso7975_without_braking_is_one(car, simulator):
    spec = CONTROLLERS["friction_only"]
    run = simulator.run(resolve_driver(car, _circle(120.0, 0.0)), spec.build(car, spec.tuning()))
    tr = run.trace
    steady = tr[(tr.t > 8.0) & (tr.t < 10.0)]
    radius = np.hypot(steady.u_f, steady.v) / steady.r
    assert radius.mean() == pytest.approx(120.0, rel=5e-3)
    ratio = iso7975_yaw_ratio(tr.t, tr.r, 10.0)
    speed = np.hypot(tr.u_f, tr.v)
    lost = np.interp(11.0, tr.t, speed) / speed[(tr.t >= 9.5) & (tr.t <= 10.0)].mean()
    assert ratio == pytest.approx(lost, abs=1e-3)
    assert ratio == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize(
    ("steering", "expected"),
    [
        ("{kind: sine_with_dwell, amplitude_A: 5, dwell_s: -0.5}",
         ["scenarios.0.steering.dwell_s", "-0.5", "greater than or equal to 0"]),
        ("{kind: zigzag, amplitude_A: 5}", ["scenarios.0.steering", "zigzag", "ramp_hold"]),
        ("{radius_m: 2.0}", ["scenarios.0.steering", "at least 5 m"]),
    ],
)  # fmt: skip
def test_bad_steering_is_one_paragraph_naming_the_key(scenario_error, steering, expected):
    text = scenario_error(f"{{name: s, steering: {steering}, braking: {{decel: 0.0}}}}")
    for part in expected:
        assert part in text, text
