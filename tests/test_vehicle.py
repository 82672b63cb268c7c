"""8-DOF vehicle: symmetries, sign conventions, the linear bicycle limit, energy bookkeeping."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from models.integration import rk4_step
from models.layout import BODY, WHEEL_SPEEDS, Input, State
from models.steady_state import SteadyStateSolver, linear_bicycle
from models.vehicle import free_rolling_state

V0 = 100 / 3.6
MU = 0.3


def simulate(step, x0, u, delta, mu=MU, seconds=3.0):
    """Integrate with 10 ms calls; ``delta`` may be a function of time."""
    x = np.array(x0, dtype=float)
    out = [x]
    for k in range(round(seconds / 0.01)):
        d = delta(k * 0.01) if callable(delta) else delta
        x = np.asarray(step(x, u, d, mu)).ravel()
        out.append(x)
    return np.array(out)


def steer_ramp(delta_0):
    return lambda t: delta_0 * min(t / 0.5, 1.0)


def test_straight_coasting_and_symmetric_braking_stay_straight(vehicle, step_10ms):
    x0 = free_rolling_state(vehicle, V0)
    for u in (np.zeros(5), Input.vector(M_fr1r=200, M_fr1l=200, M_fr2r=300, M_fr2l=300, M_rb=400)):
        traj = simulate(step_10ms, x0, u, 0.0)
        lateral = traj[:, [State.v, State.r, State.phi, State.dphi, State.y, State.psi]]
        assert np.abs(lateral).max() < 1e-12
        np.testing.assert_allclose(traj[:, State.omega_1r], traj[:, State.omega_1l], rtol=1e-14)
        np.testing.assert_allclose(traj[:, State.omega_2r], traj[:, State.omega_2l], rtol=1e-14)
    assert traj[-1, State.u_f] < V0 - 2.0  # and the brakes do brake


def test_mirror_symmetry(vehicle, step_10ms):
    x0 = free_rolling_state(vehicle, V0)
    u = Input.vector(M_fr1r=50, M_fr1l=250, M_fr2r=100, M_fr2l=400, M_rb=300)
    u_mirror = Input.vector(M_fr1r=250, M_fr1l=50, M_fr2r=400, M_fr2l=100, M_rb=300)
    a = simulate(step_10ms, x0, u, steer_ramp(0.01))
    b = simulate(step_10ms, x0, u_mirror, steer_ramp(-0.01))
    for name in ("v", "r", "phi", "dphi", "y", "psi"):
        np.testing.assert_allclose(b[:, State[name]], -a[:, State[name]], atol=1e-10)
    for name in ("u_f", "x"):
        np.testing.assert_allclose(b[:, State[name]], a[:, State[name]], rtol=1e-12)
    for right, left in (("omega_1r", "omega_1l"), ("omega_2r", "omega_2l")):
        np.testing.assert_allclose(b[:, State[right]], a[:, State[left]], rtol=1e-12)
    assert np.abs(a[:, State.r]).max() > 0.05  # a real manoeuvre, not a trivial one


def test_steady_left_turn_rolls_outward_and_loads_outer_wheels(vehicle, plant, step_10ms):
    x0 = free_rolling_state(vehicle, V0)
    traj = simulate(step_10ms, x0, np.zeros(5), steer_ramp(0.005), seconds=4.0)
    x = traj[-1]
    assert x[State.r] > 0 and x[State.y] > 0  # a left turn
    assert x[State.phi] < 0  # outward roll
    assert abs(x[State.dphi]) < 1e-3  # settled
    Fz = np.asarray(plant.signals(x, np.zeros(5), 0.005, MU)[2]).ravel()
    assert Fz[0] > Fz[1] and Fz[2] > Fz[3]  # right (outer) wheels loaded
    # load transfer moves load, it does not make any: the sum is m g up to the smooth lower
    # bound's Fz_eps^2 / (4 Fz) per wheel
    bound = 4 * vehicle.p.Fz_eps**2 / (4 * Fz.min())
    assert abs(Fz.sum() - vehicle.p.m * vehicle.p.g) < 1.01 * bound


def test_braking_only_left_wheels_yaws_left(vehicle, step_10ms):
    x0 = free_rolling_state(vehicle, V0)
    traj = simulate(step_10ms, x0, Input.vector(M_fr1l=300, M_fr2l=300), 0.0, seconds=1.0)
    assert traj[-1, State.r] > 0.01 and traj[-1, State.psi] > 0
    traj = simulate(step_10ms, x0, Input.vector(M_fr1r=300, M_fr2r=300), 0.0, seconds=1.0)
    assert traj[-1, State.r] < -0.01


@pytest.mark.parametrize("speed", [10.0, 15.0, V0, 40.0])
def test_small_steer_steady_yaw_rate_matches_linear_bicycle(vehicle, plant, params, speed):
    """Linear bicycle r = u delta / (L + K_us u^2) from the tyre's cornering stiffness."""
    bicycle = linear_bicycle(vehicle, MU)
    # the bicycle itself: axle stiffness 2 K/Fz Fz_static, and K_us = 0 because the stiffness is
    # proportional to the static axle loads (b / C_f = a / C_r)
    K = params.tyre.lateral.K_per_Fz
    assert bicycle.C_front == pytest.approx(2 * K * vehicle.Fz_static[0], rel=1e-12)
    assert bicycle.C_rear == pytest.approx(2 * K * vehicle.Fz_static[2], rel=1e-12)
    assert abs(bicycle.K_us) < 1e-15
    delta = 0.002
    r_model = SteadyStateSolver(vehicle, plant).at_steer(speed, delta, MU).x[State.r]
    # the issue asks for 3 %; the only systematic gap is the slip regulariser v_eps (0.13 % at
    # 10 m/s), so hold it to 0.5 %
    assert r_model == pytest.approx(bicycle.yaw_rate_gain(speed) * delta, rel=0.005)


def test_constant_brake_torque_energy_balance(vehicle):
    """KE drop = brake work + tyre slip dissipation (straight braking), to integration error."""
    p = vehicle.p
    x = ca.SX.sym("x", State.size())
    u = ca.SX.sym("u", Input.size())
    delta, mu = ca.SX.sym("delta"), ca.SX.sym("mu")
    dx, forces = vehicle.plant(x, u, delta, mu)
    omega = x[WHEEL_SPEEDS]
    u_w = vehicle.wheel_centre_speeds(x[BODY], delta)
    brake_power = ca.dot(vehicle.wheel_torques(u) * ca.tanh(omega / p.omega_eps), omega)
    slip_power = ca.dot(forces.Fx, p.R * omega - u_w)
    aug = ca.SX.sym("aug", State.size() + 2)
    f = ca.Function(
        "aug",
        [aug, u, delta, mu],
        [
            ca.vertcat(
                ca.substitute(ca.vertcat(dx, brake_power, slip_power), x, aug[: State.size()])
            )
        ],
    )
    z0 = np.r_[free_rolling_state(vehicle, V0), 0.0, 0.0]
    torques = Input.vector(M_fr1r=150, M_fr1l=150, M_fr2r=250, M_fr2l=250, M_rb=500)

    def kinetic(s):
        return 0.5 * p.m * s[State.u_f] ** 2 + 0.5 * p.I_w * np.sum(s[WHEEL_SPEEDS] ** 2)

    mismatch = []
    for substeps in (10, 20):  # h = 1 ms and 0.5 ms
        step = rk4_step(f, 0.01 / substeps, substeps=substeps)
        traj = simulate(step, z0, torques, 0.0, mu=0.3, seconds=3.0)
        drop = kinetic(traj[0]) - kinetic(traj[-1])
        assert drop > 1e5  # a real braking manoeuvre
        assert traj[-1, -1] > 0  # slip dissipates
        mismatch.append(abs(traj[-1, -2] + traj[-1, -1] - drop) / drop)
    # the balance closes to RK4's error: tiny, and shrinking ~h^4 with the step
    assert mismatch[0] < 1e-8
    assert mismatch[1] < mismatch[0] / 8
