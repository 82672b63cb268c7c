"""The NMPC's wheel prediction (models.ocp.wheel_stage_functions): its semi-implicit scheme
against closed forms, its one-interval error against the plant, and well posed where a wheel is
beyond its tyre's peak, where it sees the wheel lock as the plant does."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from controllers.base import ControlContext, Reference
from controllers.nmpc import NMPC, NMPCTuning
from controllers.registry import CONTROLLERS
from controllers.vse import VSETuning
from models.integration import rk4_step, semi_implicit_step
from models.ocp import WHEELS_STATE, wheel_stage_functions
from models.parameters import load_sensors
from workbench.sim.information import Information, InformationChain
from workbench.sim.scenarios import BrakingProfile, Scenario, SteeringProfile, resolve_driver
from workbench.sim.simulator import SimulationSettings, Simulator

DT, SUBSTEPS = 0.05, 5


def test_the_semi_implicit_step_is_implicit_on_a_stable_mode_explicit_on_an_unstable_one():
    """On dx = (-a x_1, +b x_2, -c x_3), x_1 and x_2 stiff: x_1 takes backward Euler's
    x / (1 + h a) (damped for any h a, where forward Euler's 1 - h a = -99 blows up), x_2 forward
    Euler's x (1 + h b) (no divisor 1 - h b to vanish at h b = 1), x_3 forward Euler's."""
    x = ca.SX.sym("x", 3)
    a, b, c, h = 1e4, 20.0, 3.0, 0.01
    f = ca.Function("f", [x], [ca.vertcat(-a * x[0], b * x[1], -c * x[2])])
    step = semi_implicit_step(f, slice(0, 2), h, substeps=2)
    got = np.asarray(step([1.0, 1.0, 1.0])).ravel()
    np.testing.assert_allclose(got, [1 / (1 + h * a) ** 2, (1 + h * b) ** 2, (1 - h * c) ** 2],
                               rtol=1e-14)  # fmt: skip


@pytest.fixture(scope="module")
def wheels(car):
    """The prediction over one 50-ms interval, the plant's own dynamics integrated finely
    (RK4 at 0.1 ms, ten times finer than the simulator's), and the wheel-centre speeds."""
    step, point = wheel_stage_functions(car, DT, SUBSTEPS)
    x, u = ca.SX.sym("x", WHEELS_STATE), ca.SX.sym("u", 5)
    delta, mu = ca.SX.sym("delta"), ca.SX.sym("mu")
    dx, _ = car.vehicle.plant(ca.vertcat(x, ca.SX.zeros(3)), u, delta, mu)
    plant = rk4_step(ca.Function("plant", [x, u, delta, mu], [dx[:WHEELS_STATE]]), 1e-4, 500)
    centre = ca.Function("centre", [x, delta], [car.vehicle.wheel_centre_speeds(x, delta)])
    return step, point, plant, centre


def _state(car, centre, z, kappa, delta):
    """z and the wheel speeds at slips ``kappa``."""
    u_w = np.asarray(centre(np.r_[z, np.zeros(4)], delta)).ravel()
    return np.r_[z, u_w * (1 + np.asarray(kappa)) / car.params.vehicle.R]


@pytest.mark.parametrize(
    ("speed", "torques", "delta", "mu"),
    [(27.8, [150, 150, 80, 80, 500], 0.03, 0.3),  # the paper's turn, braking
     (20.0, [60, 60, 60, 60, 250], 0.02, 0.1),  # ice, near the peak slip (1.2 %)
     (27.8, [600, 600, 500, 500, 800], 0.01, 0.8),  # hard braking on a dry road
     (5.0, [100, 100, 80, 80, 300], 0.1, 0.3)],  # slow: the wheels' time constant ~1 ms
)  # fmt: skip
def test_over_one_interval_the_prediction_follows_the_plant(car, wheels, speed, torques, delta,
                                                            mu):  # fmt: skip
    """From the quasi-static slips of the torques (the reduced model's), one 50-ms interval:
    the body within 1e-2 m/s and rad/s (what the 1.7e3 kg car's speeds change by over the
    interval is ~0.1 m/s), each wheel's slip within 0.01 (beside peak slips of 0.012 on ice to
    0.1 on a dry road; the slip relaxes in ~1-4 ms, the scheme's substep is 10 ms)."""
    step, _, plant, centre = wheels
    z = np.array([speed, 0.0, delta * speed / 2.7, 0.0, 0.0])
    kappa = np.asarray(car.reduced.slips(z, torques, delta, mu)).ravel()
    x0 = _state(car, centre, z, kappa, delta)
    want = np.asarray(plant(x0, torques, delta, mu)).ravel()
    got = np.asarray(step(x0, np.asarray(torques) / 1e3, delta, mu)).ravel()
    np.testing.assert_allclose(got[:3], want[:3], atol=1e-2)
    R = car.params.vehicle.R
    np.testing.assert_allclose(got[5:] * R / want[0], want[5:] * R / want[0], atol=1e-2)


def test_beyond_the_peak_the_prediction_is_defined_and_sees_the_wheels_lock(car, wheels):
    """On ice (peak slip 0.012) with both front wheels at slip -0.2 under more torque than the
    road carries: the step and its Jacobian are finite, and the front wheels' slip grows over
    the interval as the plant's does, to within 0.05 of it; the quasi-static model's slips
    stay within the peak (the torque balance has no solution beyond it: issue 24's singular
    elimination)."""
    step, point, plant, centre = wheels
    delta, mu = 0.02, 0.1
    z = np.array([20.0, 0.1, 0.05, 0.0, 0.0])
    torques = np.array([400.0, 400.0, 150.0, 150.0, 300.0])
    x0 = _state(car, centre, z, [-0.2, -0.2, -0.01, -0.01], delta)
    got = np.asarray(step(x0, torques / 1e3, delta, mu)).ravel()
    want = np.asarray(plant(x0, torques, delta, mu)).ravel()
    x, u = ca.SX.sym("x", WHEELS_STATE), ca.SX.sym("u", 5)
    x_next = step(x, u, delta, mu)
    jacobian = ca.Function("step_jacobian", [x, u], [ca.jacobian(x_next, ca.vertcat(x, u))])
    assert np.all(np.isfinite(np.asarray(jacobian(x0, torques / 1e3))))
    slip = lambda s: s[5:7] * car.params.vehicle.R / s[0] - 1  # noqa: E731  (front wheels)
    assert np.all(slip(got) < -0.3) and np.all(slip(want) < -0.3)  # locking, both
    np.testing.assert_allclose(slip(got), slip(want), atol=0.05)
    margin = np.asarray(point(x0, torques / 1e3, delta, mu)[0]).ravel()
    np.testing.assert_allclose(margin[:2], -0.2 + car.vehicle.tyre.peak_slips(mu)[0], atol=2e-3)
    quasi_static = np.asarray(car.reduced.slips(z, torques, delta, mu)).ravel()
    assert np.all(np.abs(quasi_static) <= float(car.vehicle.tyre.peak_slips(mu)[0]) + 1e-12)


class _Listener:
    """A friction-only controller that keeps the wheel speeds each Reference carries."""

    def __init__(self, car) -> None:
        spec = CONTROLLERS["friction_only"]
        self.inner = spec.build(car, spec.tuning())
        self.heard: list[tuple[float, ...] | None] = []

    def reset(self, context) -> None:
        self.inner.reset(context)

    def step(self, t, z, reference):
        self.heard.append(reference.wheel_speeds)
        return self.inner.step(t, z, reference)


# the estimated state's run builds the VSE (~1 min)
@pytest.mark.parametrize("state", ["truth", pytest.param("estimated", marks=pytest.mark.slow)])
def test_the_controller_hears_the_wheel_speeds_the_car_knows(car, simulator, state):
    """With the true state, the plant's wheel speeds at the sample; with the estimated one, the
    wheel-speed sensors' latest readings (the trace's omega_*_meas), not the truth."""

    scenario = Scenario(name="short", speed_kmh=60, duration=0.6,
                        steering=SteeringProfile(delta_0=0.0, t_start=0.1),
                        braking=BrakingProfile(t_start=0.2, decel=3.0))  # fmt: skip
    chain = InformationChain(Information(state=state), car, load_sensors(), VSETuning(),
                             simulator.settings.sample_time)  # fmt: skip
    listener = _Listener(car)
    result = simulator.run(resolve_driver(car, scenario), listener, information=chain)
    assert result.status == "ok", result.reason
    names = [f"omega_{w}" + ("_meas" if state == "estimated" else "") for w in
             ("1r", "1l", "2r", "2l")]  # fmt: skip
    heard = np.array(listener.heard[5:], dtype=float)
    np.testing.assert_allclose(heard, result.trace[names].to_numpy()[5 : 5 + len(heard)],
                               rtol=1e-12)  # fmt: skip
    truth = result.trace[[n.removesuffix("_meas") for n in names]].to_numpy()[5 : 5 + len(heard)]
    assert (np.abs(heard - truth).max() > 1e-6) == (state == "estimated")


def test_the_wheel_prediction_needs_ipopt():
    """One Gauss-Newton step per sample does not converge on the wheels' dynamics (docs/nmpc.md):
    the real-time iteration refuses the prediction, naming why and what to set."""
    with pytest.raises(ValueError, match=r"prediction 'wheels' with solver 'rti'.*use solver "):
        NMPCTuning(solver="rti", prediction="wheels")
    with pytest.raises(ValueError, match="wheel_substeps 3 would be ignored"):
        NMPCTuning(wheel_substeps=3)
    assert NMPCTuning(prediction="wheels", wheel_substeps=3).wheel_substeps == 3


def test_the_plan_starts_from_the_wheel_speeds_given_else_free_rolling(car):
    """The plan's first state is the measured z and wheel speeds; a Reference without wheel
    speeds starts each wheel free rolling at its centre's speed (u_w,i / R)."""
    nmpc = NMPC(car, NMPCTuning(prediction="wheels", horizon=3))
    z = np.array([20.0, 0.2, 0.1, -0.01, 0.0])
    given = (62.0, 63.0, 61.5, 62.5)
    R = car.params.vehicle.R
    x, delta = ca.SX.sym("x", 5), 0.02
    centre = ca.Function("centre", [x], [car.vehicle.wheel_centre_speeds(x, delta)])
    for speeds, want in ((given, np.array(given)),
                         (None, np.asarray(centre(z)).ravel() / R)):  # fmt: skip
        nmpc.reset(ControlContext(0.05))
        nmpc.step(0.0, z, Reference(0.0, delta, 1.0, 0.1, mu=0.3, wheel_speeds=speeds))
        np.testing.assert_allclose(nmpc.x_prev[5:9] * nmpc.plan.z_scale[5:], want, rtol=1e-12)
        np.testing.assert_allclose(nmpc.x_prev[:5] * nmpc.plan.z_scale[:5], z, rtol=1e-12)


@pytest.mark.slow  # ~1 min: 60 ipopt solves of the horizon-20 wheel problem
def test_by_ipopt_the_wheel_prediction_brakes_at_the_road_s_friction(car):
    """Straight-line braking demanded beyond the road (9 m/s^2 on mu 0.3): the converged NMPC on
    the wheel prediction decelerates the car at mu g (the closed form of the best straight-line
    stop: every tyre at its peak), within 2 % after the first 0.5 s, with no wheel beyond twice
    its peak slip, and the brake ECU's ABS acting for at most 50 ms of the 3 s."""
    mu = 0.3
    scenario = Scenario(name="straight", speed_kmh=100, duration=4.0, mu=mu,
                        steering=SteeringProfile(delta_0=0.0, t_start=0.5),
                        braking=BrakingProfile(t_start=1.0, ramp_s=0.05, decel=9.0))  # fmt: skip
    nmpc = NMPC(car, NMPCTuning(solver="ipopt", horizon=20, w_energy=1.0, w_yaw=10.0,
                                prediction="wheels"))  # fmt: skip
    result = Simulator(car, SimulationSettings(controller_rate_hz=20.0)).run(
        resolve_driver(car, scenario), nmpc
    )
    assert result.status == "ok", result.reason
    trace = result.trace
    steady = trace[(trace.t > 1.5) & (trace.t < 3.9)]
    g = car.params.vehicle.g
    np.testing.assert_allclose(-steady.a_x.mean(), mu * g, rtol=0.02)
    peak = float(car.vehicle.tyre.peak_slips(mu)[0])
    slips = trace[["kappa_1r", "kappa_1l", "kappa_2r", "kappa_2l"]].abs().to_numpy()
    assert slips.max() < 2 * peak
    phases = trace[[c for c in trace if c.startswith("ecu_abs_time_")]].to_numpy()
    assert np.nanmax(phases) <= 0.05  # measured: 0.015 s, on the front wheels
